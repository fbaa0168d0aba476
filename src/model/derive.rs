//! What a scene need not state for a robot, derived from its model (docs/robots.md): the IK
//! seed, the hold law's joint gains, which joints are the mobile base, and the arm's reach.

use super::{JointKind, Model, dynamics};
use crate::math::{Iso3, Mat6, Vec3};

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

/// The per-tick gain dt·K/m of the derived task-space feedback (K_s + κ)·s on the closed
/// chain's smallest inertia m. An explicit velocity feedback v⁺ = (1 − dt K/m) v rings past 1
/// (v flips sign every tick) and diverges past 2; 0.5 leaves room for what that linear model
/// leaves out (rapier's iterative grasp solve, the law's other terms). Measured: the Panda trio
/// runs at 0.84 (κ = 800), three xArm6 diverge at 2.75 with v growing 1.75 times a tick.
pub const TASK_GAIN_PER_TICK: f64 = 0.5;

/// The per-tick gain dt·d₀/m of the derived null-space damping on the robot's smallest
/// null-space inertia m. It is smaller than the task's: three iiwa saturate their torques at
/// 0.57 (d₀ = 50), while 0.06 (d₀ = 5) runs.
pub const NULL_GAIN_PER_TICK: f64 = 0.05;

/// The largest derived κ [N·s/m]: the study's value (docs/study.md, 800 against 300), which
/// the Smart SiX, the Panda and the paper's team run at.
pub const KAPPA_CAP: f64 = 800.0;

/// The largest derived null-space damping d₀ [N·m·s/rad]: the value studied on the Smart SiX.
pub const NULL_DAMPING_CAP: f64 = 50.0;

/// The inertias the adaptive law's two velocity feedbacks drive, for one robot at a
/// configuration ([`loop_inertias`]); they bound κ and d₀ (docs/robots.md, "Derived gains").
#[derive(Clone, Copy, Debug)]
pub struct LoopInertias {
    /// Λ + M_o/N: the robot's operational-space inertia at Σ_h, Λ = (J M⁻¹ Jᵀ)⁻¹, and its share
    /// of the object's (6 × 6, world axes, `[v; ω]`, kg and kg·m² mixed as κ·I₆ is). Summed over
    /// the team it is the closed chain's inertia at Σ_h, which the team's feedbacks drive
    /// together through the rigid grasps.
    pub task: Mat6,
    /// 1/λ_max(M⁻¹ N_dynᵀ) with N_dynᵀ = I − JᵀΛJM⁻¹: the smallest inertia the null-space
    /// damping d₀ N_dynᵀ s_q meets [kg·m² or kg]; infinite for a robot without redundancy.
    pub null: f64,
}

/// The smallest and the largest eigenvalue of the closed chain's inertia at Σ_h,
/// Σ_i (Λ_i + M_o/N) [kg or kg·m²]: what the team's task-space feedbacks drive.
pub fn team_task_inertia(robots: &[LoopInertias]) -> (f64, f64) {
    let e = robots
        .iter()
        .map(|l| l.task)
        .sum::<Mat6>()
        .symmetric_eigenvalues();
    (e.min(), e.max())
}

/// The per-tick gain dt·N·(K_s + κ)/m of the team's task-space feedback on the closed chain's
/// smallest inertia m (N robots each feeding (K_s + κ)·s back at Σ_h).
pub fn task_gain_per_tick(kappa: f64, k_s: f64, n_robots: usize, m: f64, dt_s: f64) -> f64 {
    dt_s * n_robots as f64 * (k_s + kappa) / m
}

/// The derived κ: the largest with [`task_gain_per_tick`] ≤ [`TASK_GAIN_PER_TICK`] on the team's
/// inertia `m`, within [0, [`KAPPA_CAP`]] [N·s/m].
pub fn kappa(k_s: f64, n_robots: usize, m: f64, dt_s: f64) -> f64 {
    (TASK_GAIN_PER_TICK * m / (n_robots as f64 * dt_s) - k_s).clamp(0.0, KAPPA_CAP)
}

/// The derived null-space damping: the largest with dt·d₀/m_null ≤ [`NULL_GAIN_PER_TICK`],
/// at most [`NULL_DAMPING_CAP`] [N·m·s/rad].
pub fn null_damping(null_inertia: f64, dt_s: f64) -> f64 {
    (NULL_GAIN_PER_TICK * null_inertia / dt_s).min(NULL_DAMPING_CAP)
}

/// The tracking gain k_p of (43) that [`KAPPA_CAP`] has in Table 2 [1/s]: a robot's position
/// stiffness κ·k_p at Σ_h is then 800 N/m, the paper's.
pub const K_P_TABLE2: f64 = 1.0;

/// How much slower the derived position loop k_p is than the velocity loop inside it, at the
/// closed chain's largest inertia (a cascade: the outer loop must not outrun the inner).
pub const K_P_CASCADE: f64 = 5.0;

/// The derived k_p of (43) [1/s]: the paper's position stiffness per robot,
/// [`KAPPA_CAP`]·[`K_P_TABLE2`], kept when κ is below the cap (k_p = 800/κ), and at most
/// 1/[`K_P_CASCADE`] of the velocity loop's slowest rate N·(K_s + κ)/m_max.
pub fn k_p(kappa: f64, k_s: f64, n_robots: usize, m_max: f64) -> f64 {
    let inner = n_robots as f64 * (k_s + kappa) / m_max;
    let stiffness = KAPPA_CAP * K_P_TABLE2;
    (stiffness / kappa.max(f64::MIN_POSITIVE)).min(inner / K_P_CASCADE)
}

/// The object's share `1/n_robots` of its inertia at Σ_h, world axes, `[v; ω]`: mass `m`, its
/// centre of mass `c_h` from Σ_h and inertia `i_c` about it, both world [m, kg·m²].
pub fn object_share(m: f64, c_h: &Vec3, i_c: &crate::math::Mat3, n_robots: usize) -> Mat6 {
    // spatial_inertia is Plücker [ω; v] about the origin: put Σ_h there and swap the blocks.
    let s = crate::math::spatial_inertia(m, c_h, i_c);
    let mut out = Mat6::zeros();
    for (r, c) in [(0, 0), (0, 3), (3, 0), (3, 3)] {
        out.fixed_view_mut::<3, 3>((r + 3) % 6, (c + 3) % 6)
            .copy_from(&s.fixed_view::<3, 3>(r, c));
    }
    out / n_robots as f64
}

/// The inertias of [`LoopInertias`] for a robot rooted at `x_wr` at configuration `q`, its
/// operational frame at `x_eh` on body `ee_body`, carrying `object_share` of the object (6 × 6,
/// world axes at Σ_h). None where M or J M⁻¹ Jᵀ is singular.
pub fn loop_inertias(
    model: &Model,
    x_wr: &Iso3,
    q: &[f64],
    ee_body: usize,
    x_eh: &Iso3,
    object_share: &Mat6,
) -> Option<LoopInertias> {
    let n = model.ndof();
    let zero = vec![0.0; n];
    let frame = super::kinematics::frame_state(model, x_wr, q, &zero, Some(ee_body), x_eh);
    let m_inv = dynamics::crba(model, x_wr, q).cholesky()?.inverse();
    let j = &frame.jacobian;
    let j_minv = j * &m_inv;
    let lambda_inv = &j_minv * j.transpose();
    let lambda = Mat6::from_fn(|r, c| lambda_inv[(r, c)]).try_inverse()?;
    // M⁻¹ N_dynᵀ = M⁻¹ − M⁻¹JᵀΛJM⁻¹, symmetric.
    let lambda_d = nalgebra::DMatrix::from_fn(6, 6, |r, c| lambda[(r, c)]);
    let p = &m_inv - j_minv.transpose() * lambda_d * &j_minv;
    let top = ((&p + p.transpose()) * 0.5).symmetric_eigenvalues().max();
    // Below round-off of M⁻¹ there is no null space.
    let null = if top > 1e-9 * m_inv.norm() {
        1.0 / top
    } else {
        f64::INFINITY
    };
    Some(LoopInertias {
        task: lambda + object_share,
        null,
    })
}
