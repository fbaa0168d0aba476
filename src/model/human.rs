//! The scripted human: the spring-damper of eq. (3) at the human grasp point,
//! f_h = K_h (p_h,d − p_h) − D_h ṗ_h with diagonal, scheduled K_h and D_h; its scene keys
//! (`[human]`) are [`Human`]. The world applies it; the leader's diagnostics (the oracle) may
//! read it, nothing else.

use serde::{Deserialize, Serialize};

use super::schedule::Schedule;
use crate::math::Vec3;

/// The scripted human: a spring-damper f_h = K_h (p_h,d − p_h) − D_h ṗ_h (eq. 3) at the human
/// grasp point, with per-axis piecewise-linear stiffness and damping schedules.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Human {
    /// False: no human force at all.
    pub enabled: bool,
    /// Human grasp point Σ_h in the object frame [m] (inside the object).
    pub grasp_point_m: [f64; 3],
    /// Human desired position p_h,d, world [m].
    pub desired_position_m: [f64; 3],
    /// Stiffness k_h per axis [N/m].
    pub stiffness: AxisSchedules,
    /// Relative standard deviation of the leader's initial estimate of π_h: each entry is the
    /// true one plus N(0, σ|π_h,i|), seeded (Section 5: 0.3).
    pub initial_estimate_error: f64,
    /// Damping d_h per axis [N·s/m].
    pub damping: AxisSchedules,
}

impl Default for Human {
    fn default() -> Self {
        Human {
            enabled: true,
            grasp_point_m: [0.0; 3],
            desired_position_m: [0.0, 0.0, 0.94],
            stiffness: AxisSchedules::constant([50.0, 50.0, 50.0]),
            initial_estimate_error: 0.3,
            damping: AxisSchedules::constant([20.0, 20.0, 20.0]),
        }
    }
}

impl Human {
    /// Its keys' ranges (`scene::validate` names a refusal `human.<field>`; that the grasp
    /// point lies inside the object is checked there, with the object).
    pub fn check(&self) -> crate::checks::Checked {
        for (table, s) in [("stiffness", &self.stiffness), ("damping", &self.damping)] {
            s.check().map_err(|r| r.within(table))?;
        }
        crate::check_fields!(self;
        non_negative: [initial_estimate_error];
        finite_entries: [desired_position_m, grasp_point_m])
    }
}

/// Keyframes `[[t_s, value], …]` per axis; linear between keyframes, constant outside.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxisSchedules {
    pub x: Schedule,
    pub y: Schedule,
    pub z: Schedule,
}

impl AxisSchedules {
    /// Each axis's schedule usable.
    pub fn check(&self) -> crate::checks::Checked {
        for (axis, s) in [("x", &self.x), ("y", &self.y), ("z", &self.z)] {
            if let Some(p) = s.problem() {
                return Err(crate::checks::Refusal::new(axis, p));
            }
        }
        Ok(())
    }

    pub fn constant(v: [f64; 3]) -> Self {
        AxisSchedules {
            x: Schedule::constant(v[0]),
            y: Schedule::constant(v[1]),
            z: Schedule::constant(v[2]),
        }
    }
    /// Values of the three axes at time `t` [s].
    pub fn at(&self, t: f64) -> [f64; 3] {
        [self.x.at(t), self.y.at(t), self.z.at(t)]
    }
}

#[derive(Clone, Debug)]
pub struct HumanModel {
    pub spec: Human,
}

impl HumanModel {
    /// Human force [N], world, at time `t` [s] for hand position `p` [m] and velocity `v` [m/s].
    pub fn force(&self, t: f64, p: &Vec3, v: &Vec3) -> Vec3 {
        if !self.spec.enabled {
            return Vec3::zeros();
        }
        let k = Vec3::from(self.spec.stiffness.at(t));
        let d = Vec3::from(self.spec.damping.at(t));
        let pd = Vec3::from(self.spec.desired_position_m);
        k.component_mul(&(pd - p)) - d.component_mul(v)
    }

    /// True parameters π_h = [d_h; k_h; K_h p_h,d] of eq. (5) at time `t` (for plots and tests).
    pub fn parameters(&self, t: f64) -> [f64; 9] {
        let k = self.spec.stiffness.at(t);
        let d = self.spec.damping.at(t);
        let pd = self.spec.desired_position_m;
        [
            d[0],
            d[1],
            d[2],
            k[0],
            k[1],
            k[2],
            k[0] * pd[0],
            k[1] * pd[1],
            k[2] * pd[2],
        ]
    }
}
