//! What a scene need not state for a robot, derived from its model (docs/robots.md): the IK
//! seed, the hold law's joint gains, which joints are the mobile base, and the arm's reach.

use super::{JointKind, Model, dynamics};
use crate::math::{Iso3, Vec3};

/// The joint error at which a derived hold gain reaches the joint's effort limit [rad or m]:
/// K_p = effort / 0.1, so a joint 0.1 rad (or m) off pushes back with its full effort.
pub const HOLD_SATURATION_ERROR: f64 = 0.1;

/// The largest ω·dt of a derived hold gain (ω = √(K_p/M_jj), the joint's own natural
/// frequency): 0.1 keeps the explicit PD far inside its stability limit ω·dt < 2.
pub const HOLD_MAX_OMEGA_DT: f64 = 0.1;

/// The fraction of the arm's reach at which a derived standoff puts the grasp from the arm's
/// first joint: near the middle of the workspace, away from the stretched-out singularity
/// and from the folded one.
pub const STANDOFF_REACH_FRACTION: f64 = 0.7;

/// The IK seed: mid-range of each joint's limits, 0 for a joint without both limits
/// (continuous), clamped into the limit it has.
pub fn ik_seed(model: &Model) -> Vec<f64> {
    model
        .joints
        .iter()
        .map(|j| {
            if j.lower.is_finite() && j.upper.is_finite() {
                0.5 * (j.lower + j.upper)
            } else {
                0.0f64.clamp(j.lower, j.upper)
            }
        })
        .collect()
}

/// The IK's starts when the seed is derived: [`ik_seed`], then 8 deterministic perturbations
/// of it (each joint ± min(0.5, range/4) rad or m, the signs following the pattern's bits);
/// setup keeps the most dexterous solution, so that a mid-range seed at a singularity (a
/// straight arm) does not leave the arm there.
pub fn ik_seeds(model: &Model) -> Vec<Vec<f64>> {
    let mid = ik_seed(model);
    let mut out = vec![mid.clone()];
    for pattern in 0..8u32 {
        out.push(
            model
                .joints
                .iter()
                .zip(&mid)
                .enumerate()
                .map(|(k, (j, &m))| {
                    let range = j.upper - j.lower;
                    let step = if range.is_finite() {
                        (0.25 * range).min(0.5)
                    } else {
                        0.5
                    };
                    let sign = if (pattern >> (k % 3)) & 1 == 1 {
                        1.0
                    } else {
                        -1.0
                    };
                    (m + sign * step).clamp(j.lower, j.upper)
                })
                .collect(),
        );
    }
    out
}

/// The hold law's joint PD gains at configuration `q` (root at the identity): per joint,
/// K_p = min(effort / [`HOLD_SATURATION_ERROR`], M_jj ω_max²) with ω_max·dt =
/// [`HOLD_MAX_OMEGA_DT`], and K_d = 2 √(K_p M_jj), critically damped on the joint's own
/// inertia M_jj (the mass matrix's diagonal, from the link masses). Returns (K_p, K_d).
pub fn hold_gains(model: &Model, q: &[f64], dt_s: f64) -> (Vec<f64>, Vec<f64>) {
    let m = dynamics::crba(model, &Iso3::identity(), q);
    let omega_max = HOLD_MAX_OMEGA_DT / dt_s;
    model
        .joints
        .iter()
        .enumerate()
        .map(|(k, j)| {
            let inertia = m[(k, k)];
            let kp = (j.effort / HOLD_SATURATION_ERROR).min(inertia * omega_max * omega_max);
            (kp, 2.0 * (kp * inertia).sqrt())
        })
        .unzip()
}

/// The joints from the root to body `ee_body`, root first.
pub fn chain(model: &Model, ee_body: usize) -> Vec<usize> {
    let mut out = vec![];
    let mut k = Some(ee_body);
    while let Some(i) = k {
        out.push(i);
        k = model.joints[i].parent;
    }
    out.reverse();
    out
}

/// The mobile base: how many joints at the head of the tool's chain are prismatic with a
/// horizontal axis (an x/y platform) and carry a revolute arm. IK leaves them where the
/// formation places the robot; 0 for a fixed-base arm, and for a robot without a revolute
/// joint on its chain (a gantry), whose prismatic joints are all it has to reach with.
pub fn base_joints(model: &Model, ee_body: usize) -> usize {
    let zero = vec![0.0; model.ndof()];
    let poses = super::kinematics::body_poses(model, &Iso3::identity(), &zero);
    let chain = chain(model, ee_body);
    let base = chain
        .iter()
        .take_while(|&&i| {
            let j = &model.joints[i];
            j.kind == JointKind::Prismatic && (poses[i].rotation * j.axis).z.abs() < 1e-9
        })
        .count();
    let arm_revolves = chain[base..]
        .iter()
        .any(|&i| model.joints[i].kind == JointKind::Revolute);
    if arm_revolves { base } else { 0 }
}

/// Where an arm reaches from ([`reach`]).
#[derive(Clone, Copy, Debug)]
pub struct Reach {
    /// The shoulder joint (index) and its origin in the root frame [m].
    pub shoulder_joint: usize,
    pub shoulder: Vec3,
    /// An upper bound on the distance from the shoulder to the tool frame [m].
    pub reach_m: f64,
}

/// The arm's reach: where its shoulder is in the root frame at configuration `q`, and an
/// upper bound on the distance from there to the tool frame, the sum of the chain's link
/// offsets after it, its prismatic joints' travel and the tool's offset [m]. The shoulder is
/// the first joint after the base whose axis is not vertical: a vertical one before it (a
/// turret) turns the arm about, and does not take the tool farther.
pub fn reach(model: &Model, ee_body: usize, x_eg: &Iso3, q: &[f64]) -> Reach {
    let chain = chain(model, ee_body);
    let poses = super::kinematics::body_poses(model, &Iso3::identity(), q);
    let arm = &chain[base_joints(model, ee_body).min(chain.len() - 1)..];
    let vertical = |i: usize| (poses[i].rotation * model.joints[i].axis).z.abs() > 1.0 - 1e-9;
    let first = arm
        .iter()
        .copied()
        .find(|&i| !vertical(i))
        .unwrap_or(arm[0]);
    let shoulder = poses[first].translation.vector;
    // Each link's offset, and a prismatic joint's travel.
    let travel = |i: usize| {
        let j = &model.joints[i];
        match j.kind {
            JointKind::Prismatic => j.lower.abs().max(j.upper.abs()),
            JointKind::Revolute => 0.0,
        }
    };
    let links: f64 = chain
        .iter()
        .skip_while(|&&i| i != first)
        .map(|&i| travel(i))
        .sum::<f64>()
        + chain
            .iter()
            .skip_while(|&&i| i != first)
            .skip(1)
            .map(|&i| model.joints[i].x_pj.translation.vector.norm())
            .sum::<f64>();
    Reach {
        shoulder_joint: first,
        shoulder,
        reach_m: links + x_eg.translation.vector.norm(),
    }
}

/// The standoff (horizontal distance from the grasp point to the root) that puts a grasp at
/// height `grasp_z` (above the root's floor) [`STANDOFF_REACH_FRACTION`] of the reach from
/// the shoulder, or, when the height alone takes more than that, 0.2 of the reach out from
/// it horizontally.
pub fn standoff(shoulder: &Vec3, reach: f64, grasp_z: f64) -> f64 {
    let dz = grasp_z - shoulder.z;
    let target = STANDOFF_REACH_FRACTION * reach;
    let horizontal =
        (target * target - dz * dz - shoulder.y * shoulder.y).max((0.2 * reach).powi(2));
    shoulder.x + horizontal.sqrt()
}
