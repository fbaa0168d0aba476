//! x_r,d: the robots' desired trajectory for the object's frame Σ_h, as χ = [x; ẋ; ẍ].
//! Until the shared-control layer exists the leader publishes x_v = x_r,d.

use crate::math::{Iso3, Vec3, Vec6, rotation_log, stack};
use crate::team::Chi;

crate::choice! {
    /// x_r,d's shape (`trajectory.kind`): stay at the initial pose, or a circle in the world's
    /// xy plane at constant orientation.
    pub enum TrajectoryKind {
        Hold = "hold",
        Circle = "circle",
    }
}

/// x_r,d: the robots' desired trajectory of Σ_h (the leader's χ_v until the shared-control
/// layer exists).
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrajectorySpec {
    /// `hold` (stay at the initial pose) or `circle` (world xy plane, constant orientation,
    /// starting at +x of the centre).
    pub kind: TrajectoryKind,
    pub centre_m: [f64; 3],
    pub radius_m: f64,
    pub period_s: f64,
    /// The circle's angular rate ramps up from 0 over this time [s].
    pub ramp_s: f64,
}

impl Default for TrajectorySpec {
    fn default() -> Self {
        TrajectorySpec {
            kind: TrajectoryKind::Hold,
            centre_m: [0.0, 0.0, 0.94],
            radius_m: 1.5,
            period_s: 3.8,
            ramp_s: 0.0,
        }
    }
}

impl TrajectorySpec {
    /// Its keys' ranges (`scene::validate` names a refusal `trajectory.<field>`).
    pub fn check(&self) -> crate::checks::Checked {
        if self.kind == TrajectoryKind::Circle {
            crate::check_fields!(self; positive: [radius_m, period_s])?;
        }
        if !self.ramp_s.is_finite() || self.ramp_s < 0.0 {
            return Err(crate::checks::Refusal::new(
                "ramp_s",
                format!("expected a finite time ≥ 0, found {}", self.ramp_s),
            ));
        }
        crate::check_fields!(self; finite_entries: [centre_m])
    }
}

#[derive(Clone, Debug)]
pub enum Reference {
    /// Stay at a pose.
    Hold { pose: Iso3 },
    /// A circle in the world xy plane at constant orientation, starting at +x of the centre.
    Circle {
        centre: Vec3,
        radius: f64,
        period: f64,
        orientation: Vec3,
        /// The angular rate ramps linearly from 0 over this time [s] (0: starts at full speed).
        ramp: f64,
    },
}

impl Reference {
    /// The reference of a scene; `initial` is Σ_h's pose at t = 0 (for `hold` and the orientation).
    pub fn from_spec(spec: &TrajectorySpec, initial: &Iso3) -> Reference {
        match spec.kind {
            TrajectoryKind::Circle => Reference::Circle {
                centre: Vec3::from(spec.centre_m),
                radius: spec.radius_m,
                period: spec.period_s,
                orientation: rotation_log(&initial.rotation),
                ramp: spec.ramp_s,
            },
            TrajectoryKind::Hold => Reference::Hold { pose: *initial },
        }
    }

    /// χ(t).
    pub fn chi(&self, t: f64) -> Chi {
        match self {
            Reference::Hold { pose } => {
                [crate::math::pose_vector(pose), Vec6::zeros(), Vec6::zeros()]
            }
            Reference::Circle {
                centre,
                radius,
                period,
                orientation,
                ramp,
            } => {
                let w = 2.0 * std::f64::consts::PI / period;
                // Phase φ(t) with φ̇ ramping from 0 to ω over `ramp`, then constant.
                let t = t.max(0.0);
                let (phi, phid, phidd) = if t < *ramp {
                    (0.5 * w * t * t / ramp, w * t / ramp, w / ramp)
                } else {
                    (w * (t - 0.5 * ramp), w, 0.0)
                };
                let (s, c) = phi.sin_cos();
                let z = Vec3::zeros();
                let r = *radius;
                [
                    stack(&(centre + r * Vec3::new(c, s, 0.0)), orientation),
                    stack(&(r * phid * Vec3::new(-s, c, 0.0)), &z),
                    stack(
                        &(r * phidd * Vec3::new(-s, c, 0.0)
                            - r * phid * phid * Vec3::new(c, s, 0.0)),
                        &z,
                    ),
                ]
            }
        }
    }
}
