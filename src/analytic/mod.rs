//! The Udwadia–Kalaba closed-chain reference (DESIGN.md §6): the constrained accelerations of
//! the whole team + object and the grasp wrenches, from the robots' own models and the
//! object's Newton–Euler equations, at a given state, joint torques and human force.
//!
//! Unconstrained system (velocities ν = [q̇_1; …; q̇_N; v_c; ω], v_c the object's COM velocity):
//! M = blockdiag(M_i(q_i), m_o I, I_w), Q = [τ_i − C_i q̇_i − g_i − η q̇_i; m_o g + f_h;
//! (p_h − c) × f_h − ω × I_w ω]. Constraints, 6 rows per grasp: the grasp frame through robot
//! i's chain moves with the object's grasp frame, differentiated twice:
//! J_g,i q̈_i − [a_c + α × r_i + ω × (ω × r_i); α] = −J̇_g,i q̇_i  (r_i = p_g,i − c), i.e.
//! A ν̇ = b. The solution is q̈ = a + L⁻ᵀ(A L⁻ᵀ)⁺(b − A a), a = M⁻¹Q, M = L Lᵀ (Cholesky; any
//! square root of M gives the same UK solution), the pseudo-inverse by SVD with its rank
//! reported. The constraint force is M(q̈ − a) = Aᵀλ; the grasp joint applies −λ_i on the
//! object (force at the grasp point, couple) and J_gᵀλ_i on the robot.

pub mod integrator;

use nalgebra::{DMatrix, DVector};

use crate::math::{Iso3, Mat3, Vec3, Vec6, orientation_error, skew, stack, transport_wrench};
use crate::model::dynamics::{crba_from, rnea_from};
use crate::model::kinematics::Kinematics;
use crate::team::JointWrench;
pub use crate::team::{TeamModel, TeamState};

/// Baumgarte stabilisation of the grasp constraints: b ← b − 2ζω ė − ω² e.
#[derive(Clone, Copy, Debug)]
pub struct Baumgarte {
    /// ω [rad/s] and ζ.
    pub omega: f64,
    pub zeta: f64,
}

/// The constrained dynamics at one state.
#[derive(Clone, Debug)]
pub struct UkSolution {
    /// q̈ per robot.
    pub qdd: Vec<DVector<f64>>,
    /// Object COM acceleration and angular acceleration, world.
    pub a_o: Vec3,
    pub alpha_o: Vec3,
    /// What each grasp applies on the object (force at the grasp point, couple), world.
    pub grasp: Vec<JointWrench>,
    /// Rank of A L⁻ᵀ and its number of rows (6N).
    pub rank: usize,
    pub rows: usize,
    /// Smallest and largest singular value of A L⁻ᵀ.
    pub sigma_min: f64,
    pub sigma_max: f64,
    /// Position [m] and angle [rad] of the worst grasp separation at this state.
    pub max_separation: (f64, f64),
}

impl UkSolution {
    /// The "solution" of a chain that has none: NaN accelerations and wrenches.
    fn non_finite(robots: usize, ndof: usize, rows: usize, max_separation: (f64, f64)) -> Self {
        let nan3 = Vec3::from_element(f64::NAN);
        UkSolution {
            qdd: vec![DVector::from_element(ndof, f64::NAN); robots],
            a_o: nan3,
            alpha_o: nan3,
            grasp: (0..robots)
                .map(|_| JointWrench {
                    force: nan3,
                    couple: nan3,
                    point: nan3,
                })
                .collect(),
            rank: 0,
            rows,
            sigma_min: f64::NAN,
            sigma_max: f64::NAN,
            max_separation,
        }
    }

    /// True when the constraint Jacobian is (numerically) rank deficient: a singular chain.
    pub fn singular(&self) -> bool {
        self.rank < self.rows
    }

    /// h_i at `p_h` (world), per grasp.
    pub fn wrenches_at(&self, p_h: &Vec3) -> Vec<Vec6> {
        self.grasp.iter().map(|g| g.about(p_h)).collect()
    }
}

/// Grasp-frame pose through robot i's chain and through the object.
fn grasp_poses(cm: &TeamModel, k: &Kinematics, x_wo: &Iso3, i: usize) -> (Iso3, Iso3) {
    let (x_eg, x_og) = &cm.grasp_frames[i];
    (k.x_wb[cm.ee_body] * x_eg, x_wo * x_og)
}

/// The constrained system M q̈ = Q + Aᵀλ, A q̈ = b of the whole chain (robots' joints, then
/// the object's acceleration at its COM), and the grasps' largest separation and rotation.
struct System {
    m: DMatrix<f64>,
    q: DVector<f64>,
    a: DMatrix<f64>,
    b: DVector<f64>,
    max_sep: (f64, f64),
}

/// Robot `i`'s block: its mass matrix and forces, and grasp i's six constraint rows (with
/// Baumgarte's terms when `stab`).
fn robot_block(
    cm: &TeamModel,
    state: &TeamState,
    tau: &[DVector<f64>],
    stab: Option<Baumgarte>,
    i: usize,
    sys: &mut System,
) {
    let n = cm.model.ndof();
    let nr = cm.robots();
    let c = state.x_wo.translation.vector;
    let w = state.w_o;
    let zero = vec![0.0; n];
    let qi = state.q[i].as_slice();
    let qdi = state.qd[i].as_slice();
    let k = Kinematics::new(&cm.model, &cm.placements[i], qi, qdi, &zero);
    let off = i * n;
    sys.m
        .view_mut((off, off), (n, n))
        .copy_from(&crba_from(&cm.model, &k));
    let bias = rnea_from(&cm.model, &k);
    let qi_force = &tau[i] - bias - &state.qd[i] * cm.joint_friction;
    sys.q.rows_mut(off, n).copy_from(&qi_force);
    // Constraint rows of grasp i.
    let (x_r, x_o) = grasp_poses(cm, &k, &state.x_wo, i);
    let p = x_r.translation.vector;
    let jac = k.point_jacobian(&cm.model, Some(cm.ee_body), &p);
    let jdqd = k.point_acceleration(Some(cm.ee_body), &p);
    let r = x_o.translation.vector - c;
    let row = 6 * i;
    sys.a.view_mut((row, off), (6, n)).copy_from(&jac);
    let obj = nr * n;
    sys.a
        .view_mut((row, obj), (3, 3))
        .copy_from(&(-Mat3::identity()));
    sys.a.view_mut((row, obj + 3), (3, 3)).copy_from(&skew(&r));
    sys.a
        .view_mut((row + 3, obj + 3), (3, 3))
        .copy_from(&(-Mat3::identity()));
    let mut bi = -jdqd + stack(&w.cross(&w.cross(&r)), &Vec3::zeros());
    if let Some(st) = stab {
        // e = robot frame − object frame; ė = robot twist − object point twist.
        let e = stack(
            &(p - x_o.translation.vector),
            &orientation_error(&x_r.rotation, &x_o.rotation),
        );
        let twist_r = jac * &state.qd[i];
        let twist_o = stack(&(state.v_o + w.cross(&r)), &w);
        let ed = Vec6::from_column_slice(twist_r.as_slice()) - twist_o;
        bi -= 2.0 * st.zeta * st.omega * ed + st.omega * st.omega * e;
    }
    sys.b.rows_mut(row, 6).copy_from(&bi);
    let sep = (p - x_o.translation.vector).norm();
    let ang = x_r.rotation.angle_to(&x_o.rotation);
    sys.max_sep = (sys.max_sep.0.max(sep), sys.max_sep.1.max(ang));
}

/// The object's block at its COM: its mass and world inertia, gravity, the human force and
/// the gyroscopic term.
fn object_block(cm: &TeamModel, state: &TeamState, f_h: &Vec3, sys: &mut System) {
    let c = state.x_wo.translation.vector;
    let w = state.w_o;
    let o = &cm.object;
    let rm = state.x_wo.rotation.to_rotation_matrix().into_inner();
    let i_w = rm * o.inertia * rm.transpose();
    let obj = cm.robots() * cm.model.ndof();
    sys.m
        .view_mut((obj, obj), (3, 3))
        .copy_from(&(o.mass_kg * Mat3::identity()));
    sys.m.view_mut((obj + 3, obj + 3), (3, 3)).copy_from(&i_w);
    let p_h = state.x_wo * nalgebra::Point3::from(o.human_point);
    let human_com = transport_wrench(&stack(f_h, &Vec3::zeros()), &p_h.coords, &c);
    sys.q
        .rows_mut(obj, 3)
        .copy_from(&(o.mass_kg * cm.gravity + human_com.fixed_rows::<3>(0)));
    sys.q
        .rows_mut(obj + 3, 3)
        .copy_from(&(human_com.fixed_rows::<3>(3) - w.cross(&(i_w * w))));
}

/// Solves the Udwadia–Kalaba equation at `state` with joint torques `tau` (per robot) and the
/// human force `f_h` at the human grasp point.
pub fn solve(
    cm: &TeamModel,
    state: &TeamState,
    tau: &[DVector<f64>],
    f_h: &Vec3,
    stab: Option<Baumgarte>,
) -> UkSolution {
    let nr = cm.robots();
    let n = cm.model.ndof();
    let dim = nr * n + 6;
    let rows = 6 * nr;
    let mut sys = System {
        m: DMatrix::zeros(dim, dim),
        q: DVector::zeros(dim),
        a: DMatrix::zeros(rows, dim),
        b: DVector::zeros(rows),
        max_sep: (0.0, 0.0),
    };
    for i in 0..nr {
        robot_block(cm, state, tau, stab, i, &mut sys);
    }
    object_block(cm, state, f_h, &mut sys);
    let System {
        m,
        q,
        a: a_mat,
        b,
        max_sep,
    } = sys;
    let obj = nr * n;

    // A mass matrix that is not positive definite (a state gone non-finite, an unphysical
    // model) has no solution: the result is then non-finite, and the engine's finite check
    // stops the run naming the tick, instead of a panic here.
    let Some(chol) = m.clone().cholesky() else {
        return UkSolution::non_finite(nr, n, rows, max_sep);
    };
    let a_free = chol.solve(&q);
    // A L⁻ᵀ = (L⁻¹ Aᵀ)ᵀ.
    let l = chol.l();
    let Some(l_inv_at) = l.solve_lower_triangular(&a_mat.transpose()) else {
        return UkSolution::non_finite(nr, n, rows, max_sep);
    };
    let b_mat = l_inv_at.transpose();
    let svd = b_mat.clone().svd(true, true);
    let smax = svd.singular_values.max();
    let tol = smax * 1e-10 * rows.max(dim) as f64;
    let rank = svd.singular_values.iter().filter(|&&s| s > tol).count();
    let smin = svd.singular_values.min();
    let rhs = &b - &a_mat * &a_free;
    let y = svd.solve(&rhs, tol).expect("SVD with U and V");
    // q̈ = a + L⁻ᵀ y.
    let corr = l
        .transpose()
        .solve_upper_triangular(&y)
        .expect("Lᵀ is invertible");
    let acc = &a_free + &corr;
    // Constraint force M(q̈ − a) = Aᵀλ = L L⁻ᵀ... : λ from (A L⁻ᵀ)ᵀ λ = L⁻¹ M (q̈ − a) = L corr'.
    // With y = (A L⁻ᵀ)⁺ rhs, Aᵀλ = L y, so λ = ((A L⁻ᵀ)ᵀ)⁺ y.
    let lambda = svd.pseudo_inverse(tol).expect("pseudo-inverse").transpose() * &y;
    let grasp = (0..nr)
        .map(|i| {
            let lf = Vec3::new(lambda[6 * i], lambda[6 * i + 1], lambda[6 * i + 2]);
            let lm = Vec3::new(lambda[6 * i + 3], lambda[6 * i + 4], lambda[6 * i + 5]);
            let k = Kinematics::at_rest(&cm.model, &cm.placements[i], state.q[i].as_slice());
            let (_, x_o) = grasp_poses(cm, &k, &state.x_wo, i);
            JointWrench {
                force: -lf,
                couple: -lm,
                point: x_o.translation.vector,
            }
        })
        .collect();
    UkSolution {
        qdd: (0..nr).map(|i| acc.rows(i * n, n).into_owned()).collect(),
        a_o: Vec3::new(acc[obj], acc[obj + 1], acc[obj + 2]),
        alpha_o: Vec3::new(acc[obj + 3], acc[obj + 4], acc[obj + 5]),
        grasp,
        rank,
        rows,
        sigma_min: smin,
        sigma_max: smax,
        max_separation: max_sep,
    }
}

/// The internal/external split of eq. (7) at Σ_h with G_i = I: h_int,i = h_i − (1/N) Σ_j h_j.
pub fn internal_wrenches(h: &[Vec6]) -> Vec<Vec6> {
    let mean: Vec6 = h.iter().sum::<Vec6>() / h.len() as f64;
    h.iter().map(|hi| hi - mean).collect()
}
