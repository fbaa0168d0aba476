//! The hold controller of the simulator core: keeps the team still with a joint PD around the
//! initial configuration, gravity compensation from the robot's own model, and its 1/N share
//! of the object's weight, applied at Σ_h through its own Jacobian (G† = (1/N)[I … I]ᵀ).

use nalgebra::DVector;

use super::agent::{Agent, AgentOutput, LocalSensors, Message, RobotSetup};
use crate::math::{Vec6, stack};
use crate::model::dynamics;

pub struct HoldAgent {
    setup: RobotSetup,
    /// Joint PD gains, n.
    kp: DVector<f64>,
    kd: DVector<f64>,
    q_hold: DVector<f64>,
}

impl HoldAgent {
    pub fn new(setup: RobotSetup, kp: &[f64], kd: &[f64]) -> Self {
        let q_hold = DVector::from_column_slice(&setup.q_initial);
        HoldAgent {
            kp: DVector::from_column_slice(kp),
            kd: DVector::from_column_slice(kd),
            q_hold,
            setup,
        }
    }

    /// The wrench this robot should apply on the object at Σ_h to carry its share of the
    /// object's weight (world, [N; N·m]); the object's orientation is read from the
    /// robot's own Σ_h pose (Σ_h is parallel to the object frame).
    pub fn weight_share(setup: &RobotSetup, pose_h: &crate::math::Iso3) -> Vec6 {
        let o = &setup.object;
        let weight = o.mass_kg * setup.gravity;
        let r_hc = pose_h.rotation * o.com_in_h;
        // Support = −(gravity wrench at Σ_h), divided among N robots.
        stack(&(-weight), &(-r_hc.cross(&weight))) / setup.team_size as f64
    }
}

impl Agent for HoldAgent {
    fn step(&mut self, s: &LocalSensors, _inbox: &[Message]) -> AgentOutput {
        let su = &self.setup;
        let frame = su.operational_frame(s.q.as_slice(), s.qd.as_slice());
        let g = dynamics::gravity(&su.model, &su.x_wr, s.q.as_slice());
        let share = Self::weight_share(su, &frame.pose);
        let pd = self.kp.component_mul(&(&self.q_hold - &s.q)) - self.kd.component_mul(&s.qd);
        let friction = &s.qd * su.joint_friction;
        let torques = pd + g + friction + frame.jacobian.transpose() * share;
        AgentOutput {
            torques,
            message: su.pose_message(s.tick, &frame),
        }
    }
}
