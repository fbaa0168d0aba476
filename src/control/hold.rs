//! The hold law of the simulator core: a joint PD around the initial configuration, gravity
//! compensation from the robot's own model, viscous-friction compensation, and its 1/N share of
//! the object's weight applied at Σ_h through its own Jacobian (G† = (1/N)[I … I]ᵀ).

use nalgebra::DVector;

use super::agent::{Belief, LocalSensors};
use crate::math::{Iso3, Vec6, stack};
use crate::model::dynamics;
use crate::model::kinematics::FrameState;

/// Joint PD gains of the hold controller, one per joint of the URDF in its order.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HoldGains {
    /// [N/m or N·m/rad]; empty = derived from the URDF: effort / 0.1 per joint, capped at
    /// M_jj (0.1/dt)² (the built-in robot: its tuned gains).
    pub kp: Vec<f64>,
    /// [N·s/m or N·m·s/rad]; empty = derived: 2 √(K_p M_jj), critically damped on the joint's
    /// own inertia M_jj (the built-in robot: its tuned gains).
    pub kd: Vec<f64>,
}

impl HoldGains {
    /// Its keys' ranges (`scene::validate` names a refusal `gains.hold.<field>`; their lengths
    /// need the URDF and are checked in `setup`).
    pub fn check(&self) -> crate::checks::Checked {
        crate::check_fields!(self; non_negative_entries: [kp, kd])
    }
}

#[derive(Clone, Debug)]
pub struct HoldLaw {
    /// Joint PD gains, n.
    kp: DVector<f64>,
    kd: DVector<f64>,
    q_hold: DVector<f64>,
}

impl HoldLaw {
    pub fn new(belief: &Belief, kp: &[f64], kd: &[f64]) -> Self {
        HoldLaw {
            kp: DVector::from_column_slice(kp),
            kd: DVector::from_column_slice(kd),
            q_hold: DVector::from_column_slice(&belief.q_initial),
        }
    }

    /// The wrench this robot should apply on the object at Σ_h to carry its share of the
    /// object's weight (world, [N; N·m]); the object's orientation is read from the robot's
    /// own Σ_h pose (Σ_h is parallel to the object frame).
    pub fn weight_share(belief: &Belief, pose_h: &Iso3) -> Vec6 {
        let o = &belief.object;
        let weight = o.mass_kg * belief.gravity;
        let r_hc = pose_h.rotation * o.com_in_h;
        stack(&(-weight), &(-r_hc.cross(&weight))) / belief.team_size as f64
    }

    /// Joint torques [N·m, N], n.
    pub fn torques(&self, belief: &Belief, s: &LocalSensors, frame: &FrameState) -> DVector<f64> {
        let g = dynamics::gravity(&belief.model, &belief.x_wr, s.q.as_slice());
        let share = Self::weight_share(belief, &frame.pose);
        let pd = self.kp.component_mul(&(&self.q_hold - &s.q)) - self.kd.component_mul(&s.qd);
        pd + g + &s.qd * belief.joint_friction + frame.jacobian.transpose() * share
    }
}
