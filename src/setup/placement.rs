//! Where the robots stand (`team.formation`, kind `ring`): robot k's root on the floor,
//! `standoff_m` outside its grasp point, facing the object; its initial configuration from IK
//! (damped least squares on the arm's joints: every joint but the mobile base's) so that its
//! grasp frame sits on the grasp point with the tool's x axis pointing into the object and its
//! z along the object's z.

use super::robot::RobotSpec;
use crate::math::{Iso3, Quat, Vec3};
use crate::model::{derive, ik};
use crate::scene::{Scene, SceneError};

/// One robot's place: its root (world ← root), its initial joints, and its grasp frame in the
/// object (X_OG).
#[derive(Clone, Debug)]
pub struct Placement {
    pub x_wr: Iso3,
    pub q0: Vec<f64>,
    pub x_og: Iso3,
}

/// Places every robot of the scene (`robots`, in team order) around the object at `x_wo`; a
/// grasp an arm cannot reach is an error naming `team.formation.standoff_m`.
pub fn place_robots(
    scene: &Scene,
    robots: &[RobotSpec],
    x_wo: &Iso3,
) -> Result<Vec<Placement>, SceneError> {
    scene
        .grasp_points()
        .iter()
        .zip(robots)
        .enumerate()
        .map(|(k, (g, robot))| place(scene, robot, x_wo, k, g))
        .collect()
}

/// Robot `k` (`robot`) at its grasp point `g` (object frame).
fn place(
    scene: &Scene,
    robot: &RobotSpec,
    x_wo: &Iso3,
    k: usize,
    g: &[f64; 3],
) -> Result<Placement, SceneError> {
    let (model, ee_body, x_eg) = (&robot.model, robot.ee_body, &robot.x_eg);
    // The base stays where it is placed: IK moves the arm's joints only.
    let chain = derive::chain(model, ee_body);
    let mut active = vec![false; model.ndof()];
    for &i in &chain[robot.base_joints..] {
        active[i] = true;
    }
    let key = if scene
        .team
        .robots
        .get(k)
        .is_some_and(|r| r.standoff_m.is_some())
    {
        format!("team.robots[{k}].standoff_m")
    } else {
        "team.formation.standoff_m".to_owned()
    };
    let key = key.as_str();
    let derived = if robot.derived.contains(&"team.formation.standoff_m") {
        format!(
            " (the standoff is unset, so {:.3} m from the arm's reach of {:.3} m)",
            robot.standoff_m, robot.reach_m
        )
    } else {
        String::new()
    };
    let g_o = Vec3::from(*g);
    let p_wg = x_wo * nalgebra::Point3::from(g_o);
    let theta = g_o.y.atan2(g_o.x);
    // Tool x points into the object (towards its axis), tool z along the object's z.
    let r_wg = x_wo.rotation * Quat::from_axis_angle(&Vec3::z_axis(), theta + std::f64::consts::PI);
    let target = Iso3::from_parts(p_wg.coords.into(), r_wg);
    let mut outward = r_wg * -Vec3::x();
    outward.z = 0.0;
    let outward = if outward.norm() > 1e-9 {
        outward.normalize()
    } else {
        Vec3::x()
    };
    let root_p = p_wg.coords + outward * robot.standoff_m;
    let yaw = outward.y.atan2(outward.x) + std::f64::consts::PI;
    let x_wr = Iso3::from_parts(
        Vec3::new(root_p.x, root_p.y, 0.0).into(),
        Quat::from_axis_angle(&Vec3::z_axis(), yaw),
    );
    // Farther than the reach from the shoulder, no IK gets there: say so with the reach.
    let shoulder = x_wr * nalgebra::Point3::from(robot.shoulder);
    let distance = (p_wg - shoulder).norm();
    if distance > robot.reach_m {
        return Err(SceneError::new(
            &scene.source,
            key,
            format!(
                "robot {} cannot reach its grasp at {:.3?} m (world): it is \
                 {distance:.3} m from the arm's shoulder (joint `{}`), beyond the arm's \
                 reach of {:.3} m{derived}; move the robots (standoff) or the object",
                k + 1,
                p_wg.coords.as_slice(),
                model.joints[robot.shoulder_joint].name,
                robot.reach_m
            ),
        ));
    }
    let q0 = ik::solve_frame_dexterous(
        model,
        &x_wr,
        &robot.ik_starts,
        ee_body,
        x_eg,
        &target,
        &active,
        robot.reach_m,
    )
    .map_err(|f| {
        SceneError::new(
            &scene.source,
            key,
            format!(
                "robot {} cannot reach its grasp at {:.3?} m (world) from its root at \
                 {:.3?} m: IK stops {:.3e} m / {:.3e} rad away{}{derived}; move the \
                 robots (standoff) or the object",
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
}
