//! The hold law of the simulator core: a joint PD around the initial configuration, gravity
//! compensation from the robot's own model, viscous-friction compensation, and its 1/N share of
//! the object's weight applied at Σ_h through its own Jacobian (G† = (1/N)[I … I]ᵀ).

use nalgebra::DVector;

use super::agent::{LocalSensors, RobotSetup};
use crate::math::{Iso3, Vec6, stack};
use crate::model::dynamics;
use crate::model::kinematics::FrameState;

#[derive(Clone, Debug)]
pub struct HoldLaw {
    /// Joint PD gains, n.
    kp: DVector<f64>,
    kd: DVector<f64>,
    q_hold: DVector<f64>,
}

impl HoldLaw {
    pub fn new(setup: &RobotSetup, kp: &[f64], kd: &[f64]) -> Self {
        HoldLaw {
            kp: DVector::from_column_slice(kp),
            kd: DVector::from_column_slice(kd),
            q_hold: DVector::from_column_slice(&setup.q_initial),
        }
    }

    /// The wrench this robot should apply on the object at Σ_h to carry its share of the
    /// object's weight (world, [N; N·m]); the object's orientation is read from the robot's
    /// own Σ_h pose (Σ_h is parallel to the object frame).
    pub fn weight_share(setup: &RobotSetup, pose_h: &Iso3) -> Vec6 {
        let o = &setup.object;
        let weight = o.mass_kg * setup.gravity;
        let r_hc = pose_h.rotation * o.com_in_h;
        stack(&(-weight), &(-r_hc.cross(&weight))) / setup.team_size as f64
    }

    /// Joint torques [N·m, N], n.
    pub fn torques(
        &self,
        setup: &RobotSetup,
        s: &LocalSensors,
        frame: &FrameState,
    ) -> DVector<f64> {
        let g = dynamics::gravity(&setup.model, &setup.x_wr, s.q.as_slice());
        let share = Self::weight_share(setup, &frame.pose);
        let pd = self.kp.component_mul(&(&self.q_hold - &s.q)) - self.kd.component_mul(&s.qd);
        pd + g + &s.qd * setup.joint_friction + frame.jacobian.transpose() * share
    }
}
