//! Inverse kinematics of a frame by damped least squares (Levenberg–Marquardt), used to find
//! the initial configuration in which each grasp frame sits on its grasp point.

use nalgebra::{DMatrix, DVector};

use super::Model;
use super::kinematics::Kinematics;
use crate::math::{Iso3, Vec6, orientation_error, stack};

/// Why IK stopped without reaching the target.
#[derive(Clone, Debug, PartialEq)]
pub struct IkFailure {
    /// Remaining position error [m] and orientation error [rad].
    pub position_error: f64,
    pub orientation_error: f64,
    /// True when the best configuration found sits on a joint limit.
    pub at_limit: bool,
}

/// Pose error `[p_t − p; log(R_t Rᵀ)]` between a target and the current pose.
pub fn pose_error(target: &Iso3, current: &Iso3) -> Vec6 {
    stack(
        &(target.translation.vector - current.translation.vector),
        &orientation_error(&target.rotation, &current.rotation),
    )
}

/// Solves for q (only the joints with `active[i]`, the others stay at `q0`) so that the frame at
/// `x_bf` on `body` reaches `target`, within the joint limits. Tolerances: 1e-10 m, 1e-10 rad.
pub fn solve_frame(
    model: &Model,
    x_wr: &Iso3,
    q0: &[f64],
    body: usize,
    x_bf: &Iso3,
    target: &Iso3,
    active: &[bool],
) -> Result<Vec<f64>, IkFailure> {
    let n = model.ndof();
    let cols: Vec<usize> = (0..n).filter(|&i| active[i]).collect();
    let mut q = q0.to_vec();
    let mut lambda = 1e-3;
    let err_of = |q: &[f64]| {
        let k = Kinematics::at_rest(model, x_wr, q);
        pose_error(target, &(k.x_wb[body] * x_bf))
    };
    let mut e = err_of(&q);
    for _ in 0..500 {
        if e.fixed_rows::<3>(0).norm() < 1e-10 && e.fixed_rows::<3>(3).norm() < 1e-10 {
            return Ok(q);
        }
        let k = Kinematics::at_rest(model, x_wr, &q);
        let p = (k.x_wb[body] * x_bf).translation.vector;
        let j_full = k.point_jacobian(model, Some(body), &p);
        let j = DMatrix::from_fn(6, cols.len(), |r, c| j_full[(r, cols[c])]);
        let jjt = &j * j.transpose() + DMatrix::identity(6, 6) * lambda;
        let Some(y) = jjt
            .cholesky()
            .map(|ch| ch.solve(&DVector::from_column_slice(e.as_slice())))
        else {
            break;
        };
        let dq = j.transpose() * y;
        let mut trial = q.clone();
        for (c, &i) in cols.iter().enumerate() {
            trial[i] = (q[i] + dq[c]).clamp(model.joints[i].lower, model.joints[i].upper);
        }
        let e_trial = err_of(&trial);
        if e_trial.norm() < e.norm() {
            q = trial;
            e = e_trial;
            lambda = (lambda * 0.3).max(1e-12);
        } else {
            lambda *= 10.0;
            if lambda > 1e6 {
                break;
            }
        }
    }
    let at_limit = cols.iter().any(|&i| {
        let j = &model.joints[i];
        (q[i] - j.lower).abs() < 1e-9 || (q[i] - j.upper).abs() < 1e-9
    });
    Err(IkFailure {
        position_error: e.fixed_rows::<3>(0).norm(),
        orientation_error: e.fixed_rows::<3>(3).norm(),
        at_limit,
    })
}

/// How far configuration `q` is from a singularity of the frame at `x_bf` on `body`: the
/// smallest singular value of its 6 × (active joints) Jacobian, with the linear rows divided by
/// `length_m` so that metres and radians weigh alike.
pub fn dexterity(
    model: &Model,
    x_wr: &Iso3,
    q: &[f64],
    body: usize,
    x_bf: &Iso3,
    active: &[bool],
    length_m: f64,
) -> f64 {
    let cols: Vec<usize> = (0..model.ndof()).filter(|&i| active[i]).collect();
    let k = Kinematics::at_rest(model, x_wr, q);
    let p = (k.x_wb[body] * x_bf).translation.vector;
    let j_full = k.point_jacobian(model, Some(body), &p);
    let j = DMatrix::from_fn(6, cols.len(), |r, c| {
        j_full[(r, cols[c])] / if r < 3 { length_m } else { 1.0 }
    });
    let s = j.singular_values();
    // Fewer active joints than 6: the rank is at most their number.
    s.iter()
        .take(6.min(cols.len()))
        .copied()
        .fold(f64::INFINITY, f64::min)
}

/// [`solve_frame`] from each seed in turn; of the solutions, the one with the largest
/// [`dexterity`] (the first, on a tie). Fails as the seed that came closest did.
#[allow(clippy::too_many_arguments)]
pub fn solve_frame_dexterous(
    model: &Model,
    x_wr: &Iso3,
    seeds: &[Vec<f64>],
    body: usize,
    x_bf: &Iso3,
    target: &Iso3,
    active: &[bool],
    length_m: f64,
) -> Result<Vec<f64>, IkFailure> {
    let mut best: Option<(f64, Vec<f64>)> = None;
    let mut closest: Option<IkFailure> = None;
    for seed in seeds {
        match solve_frame(model, x_wr, seed, body, x_bf, target, active) {
            Ok(q) => {
                let d = dexterity(model, x_wr, &q, body, x_bf, active, length_m);
                if best.as_ref().is_none_or(|(b, _)| d > *b) {
                    best = Some((d, q));
                }
            }
            Err(f) => {
                let size = |f: &IkFailure| f.position_error + f.orientation_error;
                if closest.as_ref().is_none_or(|c| size(&f) < size(c)) {
                    closest = Some(f);
                }
            }
        }
    }
    match (best, closest) {
        (Some((_, q)), _) => Ok(q),
        (None, Some(f)) => Err(f),
        (None, None) => Err(IkFailure {
            position_error: f64::INFINITY,
            orientation_error: f64::INFINITY,
            at_limit: false,
        }),
    }
}
