//! x_r,d: the robots' desired trajectory for the object's frame Σ_h, as χ = [x; ẋ; ẍ].
//! Until the shared-control layer exists the leader publishes x_v = x_r,d.

use crate::control::trajectory_observer::Chi;
use crate::math::{Iso3, Vec3, Vec6, rotation_log, stack};
use crate::scene::TrajectorySpec;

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
    },
}

impl Reference {
    /// The reference of a scene; `initial` is Σ_h's pose at t = 0 (for `hold` and the orientation).
    pub fn from_spec(spec: &TrajectorySpec, initial: &Iso3) -> Reference {
        match spec.kind.as_str() {
            "circle" => Reference::Circle {
                centre: Vec3::from(spec.centre_m),
                radius: spec.radius_m,
                period: spec.period_s,
                orientation: rotation_log(&initial.rotation),
            },
            _ => Reference::Hold { pose: *initial },
        }
    }

    /// χ(t).
    pub fn chi(&self, t: f64) -> Chi {
        match self {
            Reference::Hold { pose } => [
                stack(&pose.translation.vector, &rotation_log(&pose.rotation)),
                Vec6::zeros(),
                Vec6::zeros(),
            ],
            Reference::Circle {
                centre,
                radius,
                period,
                orientation,
            } => {
                let w = 2.0 * std::f64::consts::PI / period;
                let (s, c) = (w * t).sin_cos();
                let z = Vec3::zeros();
                [
                    stack(&(centre + *radius * Vec3::new(c, s, 0.0)), orientation),
                    stack(&(*radius * w * Vec3::new(-s, c, 0.0)), &z),
                    stack(&(-*radius * w * w * Vec3::new(c, s, 0.0)), &z),
                ]
            }
        }
    }
}
