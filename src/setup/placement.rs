//! Where the robots stand (`team.formation`, kind `ring`): robot k's root on the floor,
//! `standoff_m` outside its grasp point, facing the object; its initial configuration from IK
//! (damped least squares on the arm joints) so that its grasp frame sits on the grasp point with
//! the tool's x axis pointing into the object and its z along the object's z.

use crate::math::{Iso3, Quat, Vec3};
use crate::model::{JointKind, Model, ik};
use crate::scene::{Scene, SceneError};

/// One robot's place: its root (world ← root), its initial joints, and its grasp frame in the
/// object (X_OG).
#[derive(Clone, Debug)]
pub struct Placement {
    pub x_wr: Iso3,
    pub q0: Vec<f64>,
    pub x_og: Iso3,
}

/// Places every robot of the scene around the object at `x_wo`; a grasp the arm cannot reach
/// is an error naming `team.formation.standoff_m`.
pub fn place_robots(
    scene: &Scene,
    model: &Model,
    ee_body: usize,
    x_eg: &Iso3,
    x_wo: &Iso3,
) -> Result<Vec<Placement>, SceneError> {
    // The base stays where it is placed: IK moves the (revolute) arm joints only.
    let active: Vec<bool> = model
        .joints
        .iter()
        .map(|j| j.kind == JointKind::Revolute)
        .collect();
    scene
        .grasp_points()
        .iter()
        .enumerate()
        .map(|(k, g)| {
            let g_o = Vec3::from(*g);
            let p_wg = x_wo * nalgebra::Point3::from(g_o);
            let theta = g_o.y.atan2(g_o.x);
            // Tool x points into the object (towards its axis), tool z along the object's z.
            let r_wg = x_wo.rotation
                * Quat::from_axis_angle(&Vec3::z_axis(), theta + std::f64::consts::PI);
            let target = Iso3::from_parts(p_wg.coords.into(), r_wg);
            let mut outward = r_wg * -Vec3::x();
            outward.z = 0.0;
            let outward = if outward.norm() > 1e-9 {
                outward.normalize()
            } else {
                Vec3::x()
            };
            let root_p = p_wg.coords + outward * scene.team.formation.standoff_m;
            let yaw = outward.y.atan2(outward.x) + std::f64::consts::PI;
            let x_wr = Iso3::from_parts(
                Vec3::new(root_p.x, root_p.y, 0.0).into(),
                Quat::from_axis_angle(&Vec3::z_axis(), yaw),
            );
            let q0 = ik::solve_frame(
                model,
                &x_wr,
                &scene.team.ik_seed,
                ee_body,
                x_eg,
                &target,
                &active,
            )
            .map_err(|f| {
                SceneError::new(
                    &scene.source,
                    "team.formation.standoff_m",
                    format!(
                        "robot {} cannot reach its grasp at {:.3?} m (world) from its root at \
                         {:.3?} m: IK stops {:.3e} m / {:.3e} rad away{}; move the robots \
                         (standoff) or the object",
                        k + 1,
                        p_wg.coords.as_slice(),
                        x_wr.translation.vector.as_slice(),
                        f.position_error,
                        f.orientation_error,
                        if f.at_limit {
                            " with a joint at its limit"
                        } else {
                            ""
                        }
                    ),
                )
            })?;
            Ok(Placement {
                x_wr,
                q0,
                x_og: x_wo.inverse() * target,
            })
        })
        .collect()
}
