//! The Udwadia–Kalaba closed-chain reference (docs/architecture.md, "The analytic reference"): the
//! constrained accelerations of the whole team + object and the grasp wrenches, from the robots'
//! own models and the object's Newton–Euler equations, at a given state, joint torques and human
//! force.
//!
//! Unconstrained system (velocities ν = [q̇_1; …; q̇_N; v_c; ω], v_c the object's COM velocity):
//! M = blockdiag(M_i(q_i), m_o I, I_w), Q = [τ_i − C_i q̇_i − g_i − η q̇_i; m_o g + f_h;
//! (p_h − c) × f_h − ω × I_w ω]. Constraints, 6 rows per grasp: the grasp frame through robot
//! i's chain moves with the object's grasp frame, differentiated twice:
//! J_g,i q̈_i − [a_c + α × r_i + ω × (ω × r_i); α] = −J̇_g,i q̇_i  (r_i = p_g,i − c), i.e.
//! A ν̇ = b. The solution is q̈ = a + L⁻ᵀ(A L⁻ᵀ)⁺(b − A a), a = M⁻¹Q, M = L Lᵀ (Cholesky; any
//! square root of M gives the same UK solution). [`solve`] uses the chain's block structure
//! (linear in N; where A has full row rank the pseudo-inverse is the inverse of
//! S = A M⁻¹ Aᵀ); [`solve_dense`] the SVD of the whole A L⁻ᵀ with its rank reported. The constraint force is M(q̈ − a) = Aᵀλ; the grasp joint applies −λ_i on the
//! object (force at the grasp point, couple) and J_gᵀλ_i on the robot.

pub mod integrator;

use nalgebra::{DMatrix, DVector, Matrix6};

use crate::math::RigidInertia;
use crate::math::{Iso3, Mat3, Vec3, Vec6, orientation_error, skew, stack, transport_wrench};
use crate::model::dynamics::{crba_into, rnea_into};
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
    /// Smallest and largest singular value of A L⁻ᵀ (the dense route only; NaN from the
    /// structured one, whose rank is full by construction).
    pub sigma_min: f64,
    pub sigma_max: f64,
    /// Position [m] and angle [rad] of the worst grasp separation at this state.
    pub max_separation: (f64, f64),
}

impl UkSolution {
    /// The "solution" of a chain that has none: NaN accelerations and wrenches.
    fn non_finite(sizes: &[usize], rows: usize, max_separation: (f64, f64)) -> Self {
        let nan3 = Vec3::from_element(f64::NAN);
        let robots = sizes.len();
        UkSolution {
            qdd: sizes
                .iter()
                .map(|&n| DVector::from_element(n, f64::NAN))
                .collect(),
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

/// Grasp-frame pose through robot i's chain (its end-effector body at `x_ee`) and through the
/// object.
fn grasp_poses(cm: &TeamModel, x_ee: &Iso3, x_wo: &Iso3, i: usize) -> (Iso3, Iso3) {
    let (x_eg, x_og) = &cm.grasp_frames[i];
    (x_ee * x_eg, x_wo * x_og)
}

/// Per grasp, (position [m], angle [rad]) between its frame through the robot's chain and
/// through the object, at `state`, into `out`.
pub fn grasp_separations_into(cm: &TeamModel, state: &TeamState, out: &mut Vec<(f64, f64)>) {
    out.clear();
    out.extend((0..cm.robots()).map(|i| {
        let x_wb = crate::model::kinematics::body_poses(
            cm.model(i),
            &cm.placements[i],
            state.q[i].as_slice(),
        );
        let (x_r, x_o) = grasp_poses(cm, &x_wb[cm.ee_body(i)], &state.x_wo, i);
        separation(&x_r, &x_o)
    }));
}

/// Position [m] and angle [rad] between a grasp's frame through the robot and through the
/// object.
fn separation(x_r: &Iso3, x_o: &Iso3) -> (f64, f64) {
    (
        (x_r.translation.vector - x_o.translation.vector).norm(),
        x_r.rotation.angle_to(&x_o.rotation),
    )
}

/// Robot i's part of the constrained system: its mass matrix and forces, and grasp i's six
/// constraint rows J_i q̈_i + C_i ν̇_o = b_i (C_i the object's columns).
#[derive(Clone, Debug)]
struct RobotBlock {
    /// M_i (n × n) and Q_i = τ_i − C q̇ − g − η q̇ (n).
    m: DMatrix<f64>,
    q: DVector<f64>,
    /// J_g,i (6 × n), C_i (6 × 6), b_i.
    j: DMatrix<f64>,
    c: Matrix6<f64>,
    b: Vec6,
    /// The grasp point on the object, world [m].
    point: Vec3,
    /// Separation [m] and rotation [rad] of the grasp at this state.
    separation: (f64, f64),
}

impl RobotBlock {
    fn empty(n: usize) -> RobotBlock {
        RobotBlock {
            m: DMatrix::zeros(n, n),
            q: DVector::zeros(n),
            j: DMatrix::zeros(6, n),
            c: Matrix6::zeros(),
            b: Vec6::zeros(),
            point: Vec3::zeros(),
            separation: (0.0, 0.0),
        }
    }
}

/// One robot's room for its block: the kinematic pass, the composite inertias, RNEA's
/// per-body force and moment and its result.
#[derive(Clone, Debug)]
struct RobotScratch {
    k: Kinematics,
    ic: Vec<RigidInertia>,
    force: Vec<Vec3>,
    moment: Vec<Vec3>,
    bias: DVector<f64>,
}

impl RobotScratch {
    fn new(n: usize) -> RobotScratch {
        RobotScratch {
            k: Kinematics::empty(n),
            ic: Vec::with_capacity(n),
            force: Vec::with_capacity(n),
            moment: Vec::with_capacity(n),
            bias: DVector::zeros(n),
        }
    }
}

/// What [`solve_with`] keeps between calls: every robot's block and the room to make it, so
/// that a step of the analytic engine makes them without allocating.
#[derive(Clone, Debug, Default)]
pub struct SolveScratch {
    robots: Vec<RobotScratch>,
    blocks: Vec<RobotBlock>,
}

impl SolveScratch {
    /// The robots' blocks at `state` (with Baumgarte's terms in b_i when `stab`).
    fn blocks(
        &mut self,
        cm: &TeamModel,
        state: &TeamState,
        tau: &[DVector<f64>],
        stab: Option<Baumgarte>,
    ) -> &[RobotBlock] {
        let nr = cm.robots();
        // Sized per robot once (a team may mix robots of different sizes).
        if self.robots.len() != nr {
            self.robots = (0..nr)
                .map(|i| RobotScratch::new(cm.model(i).ndof()))
                .collect();
            self.blocks = (0..nr)
                .map(|i| RobotBlock::empty(cm.model(i).ndof()))
                .collect();
        }
        for (i, (room, block)) in self.robots.iter_mut().zip(&mut self.blocks).enumerate() {
            robot_block_into(cm, state, tau, stab, i, room, block);
        }
        &self.blocks
    }
}

/// Robot `i`'s block (with Baumgarte's terms in b_i when `stab`), made in `room` into `out`
/// (both sized for the model's n).
fn robot_block_into(
    cm: &TeamModel,
    state: &TeamState,
    tau: &[DVector<f64>],
    stab: Option<Baumgarte>,
    i: usize,
    room: &mut RobotScratch,
    out: &mut RobotBlock,
) {
    let c = state.x_wo.translation.vector;
    let w = state.w_o;
    let qi = state.q[i].as_slice();
    let qdi = state.qd[i].as_slice();
    let k = &mut room.k;
    // q̈ = 0 (`None`): the pass gives the bias J̇q̇ terms RNEA needs.
    let model = cm.model(i);
    let ee = cm.ee_body(i);
    k.update(model, &cm.placements[i], qi, qdi, None);
    crba_into(model, k, &mut room.ic, &mut out.m);
    rnea_into(model, k, &mut room.force, &mut room.moment, &mut room.bias);
    // Q_i = τ_i − bias − η q̇_i, entry by entry as `&τ − bias − &q̇ * η` computes it.
    for (r, q) in out.q.iter_mut().enumerate() {
        *q = (tau[i][r] - room.bias[r]) - state.qd[i][r] * cm.joint_friction;
    }
    let (x_r, x_o) = grasp_poses(cm, &k.x_wb[ee], &state.x_wo, i);
    let p = x_r.translation.vector;
    k.point_jacobian_into(model, Some(ee), &p, &mut out.j);
    let jdqd = k.point_acceleration(Some(ee), &p);
    let r = x_o.translation.vector - c;
    // −[a_c + α × r; α] = −[I, −[r]×; 0, I] ν̇_o.
    let mut c_i = Matrix6::zeros();
    c_i.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&(-Mat3::identity()));
    c_i.fixed_view_mut::<3, 3>(0, 3).copy_from(&skew(&r));
    c_i.fixed_view_mut::<3, 3>(3, 3)
        .copy_from(&(-Mat3::identity()));
    let mut bi = -jdqd + stack(&w.cross(&w.cross(&r)), &Vec3::zeros());
    if let Some(st) = stab {
        // e = robot frame − object frame; ė = robot twist − object point twist.
        let e = stack(
            &(p - x_o.translation.vector),
            &orientation_error(&x_r.rotation, &x_o.rotation),
        );
        // J q̇ (`gemv` with α = 1, β = 0, as `&J * &q̇` computes it).
        let mut twist_r = Vec6::zeros();
        twist_r.gemv(1.0, &out.j, &state.qd[i], 0.0);
        let twist_o = stack(&(state.v_o + w.cross(&r)), &w);
        let ed = twist_r - twist_o;
        bi -= 2.0 * st.zeta * st.omega * ed + st.omega * st.omega * e;
    }
    out.c = c_i;
    out.b = bi;
    out.point = x_o.translation.vector;
    out.separation = separation(&x_r, &x_o);
}

/// The object's block at its COM: M_o = blockdiag(m_o I, I_w) and Q_o = [m_o g + f_h;
/// (p_h − c) × f_h − ω × I_w ω].
fn object_block(cm: &TeamModel, state: &TeamState, f_h: &Vec3) -> (Matrix6<f64>, Vec6) {
    let c = state.x_wo.translation.vector;
    let w = state.w_o;
    let o = &cm.object;
    let rm = state.x_wo.rotation.to_rotation_matrix().into_inner();
    let i_w = rm * o.inertia * rm.transpose();
    let mut m = Matrix6::zeros();
    m.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&(o.mass_kg * Mat3::identity()));
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(&i_w);
    let p_h = state.x_wo * nalgebra::Point3::from(o.human_point);
    let human_com = transport_wrench(&stack(f_h, &Vec3::zeros()), &p_h.coords, &c);
    let q = stack(
        &(o.mass_kg * cm.gravity + human_com.fixed_rows::<3>(0)),
        &(human_com.fixed_rows::<3>(3) - w.cross(&(i_w * w))),
    );
    (m, q)
}

/// Solves the Udwadia–Kalaba equation at `state` with joint torques `tau` (per robot) and the
/// human force `f_h` at the human grasp point, with the chain's structure: per robot the
/// Cholesky factor of M_i and the 6 × 6 block D_i = J_i M_i⁻¹ J_iᵀ, then the constraint
/// system S λ = b − A a, S = blockdiag(D_i) + C M_o⁻¹ Cᵀ, by the Woodbury identity through the
/// object's 6 × 6 block K = M_o + Σ C_iᵀ D_i⁻¹ C_i — linear in N. A grasp whose D_i is
/// (numerically) singular, a robot at a singular configuration, falls back to the dense
/// pseudo-inverse of [`solve_dense`], which reports the rank.
pub fn solve(
    cm: &TeamModel,
    state: &TeamState,
    tau: &[DVector<f64>],
    f_h: &Vec3,
    stab: Option<Baumgarte>,
) -> UkSolution {
    solve_with(&mut SolveScratch::default(), cm, state, tau, f_h, stab)
}

/// [`solve`] with the robots' blocks made in `scratch` (kept by the caller between steps).
pub fn solve_with(
    scratch: &mut SolveScratch,
    cm: &TeamModel,
    state: &TeamState,
    tau: &[DVector<f64>],
    f_h: &Vec3,
    stab: Option<Baumgarte>,
) -> UkSolution {
    let blocks = scratch.blocks(cm, state, tau, stab);
    let object = object_block(cm, state, f_h);
    structured(blocks, &object).unwrap_or_else(|| dense(blocks, &object))
}

/// Ratio of the smallest to the largest squared Cholesky pivot of D_i (≈ its inverse condition
/// number) below which the structured solve leaves the grasp to the dense route: D_i⁻¹ would
/// amplify rounding by more than 1e8 (`tests/analytic.rs`, `the_structured_solve_is_the_dense_one`,
/// compares the two routes).
const SINGULAR_PIVOT: f64 = 1e-8;

/// The structured solve, or `None` when a block is not safely positive definite.
fn structured(blocks: &[RobotBlock], (m_o, q_o): &(Matrix6<f64>, Vec6)) -> Option<UkSolution> {
    let chol_o = m_o.cholesky()?;
    let a_o = chol_o.solve(q_o);
    let mut per_robot = Vec::with_capacity(blocks.len());
    let mut k = *m_o;
    let mut ctu = Vec6::zeros();
    for bl in blocks {
        let chol = bl.m.clone().cholesky()?;
        let a = chol.solve(&bl.q);
        let minv_jt = chol.solve(&bl.j.transpose());
        let d = Matrix6::from_iterator((&bl.j * &minv_jt).iter().copied());
        let chol_d = d.cholesky()?;
        let l = chol_d.l();
        let (lo, hi) = (0..6).fold((f64::MAX, 0.0f64), |(lo, hi), k| {
            let p = l[(k, k)] * l[(k, k)];
            (lo.min(p), hi.max(p))
        });
        // (NaN pivots fail this too.)
        if lo.is_nan() || lo <= SINGULAR_PIVOT * hi {
            return None;
        }
        let r = bl.b - Vec6::from_column_slice((&bl.j * &a).as_slice()) - bl.c * a_o;
        let u = chol_d.solve(&r);
        let e = chol_d.solve(&bl.c);
        k += bl.c.transpose() * e;
        ctu += bl.c.transpose() * u;
        per_robot.push((a, minv_jt, u, e));
    }
    let w = k.cholesky()?.solve(&ctu);
    let mut qdd = Vec::with_capacity(blocks.len());
    let mut grasp = Vec::with_capacity(blocks.len());
    let mut object_force = Vec6::zeros();
    for (bl, (a, minv_jt, u, e)) in blocks.iter().zip(per_robot) {
        let lambda = u - e * w;
        qdd.push(a + minv_jt * DVector::from_column_slice(lambda.as_slice()));
        object_force += bl.c.transpose() * lambda;
        grasp.push(JointWrench {
            force: -lambda.fixed_rows::<3>(0).into_owned(),
            couple: -lambda.fixed_rows::<3>(3).into_owned(),
            point: bl.point,
        });
    }
    let acc_o = a_o + chol_o.solve(&object_force);
    let rows = 6 * blocks.len();
    let sol = UkSolution {
        qdd,
        a_o: acc_o.fixed_rows::<3>(0).into_owned(),
        alpha_o: acc_o.fixed_rows::<3>(3).into_owned(),
        grasp,
        rank: rows,
        rows,
        sigma_min: f64::NAN,
        sigma_max: f64::NAN,
        max_separation: max_separation(blocks),
    };
    let finite = sol.qdd.iter().all(|q| q.iter().all(|x| x.is_finite()))
        && sol
            .a_o
            .iter()
            .chain(sol.alpha_o.iter())
            .all(|x| x.is_finite());
    finite.then_some(sol)
}

fn max_separation(blocks: &[RobotBlock]) -> (f64, f64) {
    blocks.iter().fold((0.0, 0.0), |(d, a), b| {
        (d.max(b.separation.0), a.max(b.separation.1))
    })
}

/// The SVD of `b`, checked: nalgebra's occasionally returns factors that do not reconstruct
/// the matrix (dimforge/nalgebra#1172; met here at 1 of 20 random states of the paper's team,
/// ‖UΣVᵀ − B‖ = 2.2e-3 against 1e-12 for Bᵀ's; and, after a change of rounding in the bodies'
/// inertias, at an N = 12 state for both B and Bᵀ, 1.4e-6 and 2.3e-6, where B with its rows
/// reversed reconstructs to rounding). When
/// UΣVᵀ misses B by more than 1e-10 of its largest entry, the SVD of the same matrix with its
/// rows or columns in another order is tried, each a different path through nalgebra's
/// iteration (the permutation is undone in the factors, exactly): Bᵀ (B = V'ΣU'ᵀ), then B with
/// its rows reversed (B = (P U')ΣVᵀ), then with its columns reversed (B = UΣ(V'ᵀ P)); the first
/// that reconstructs B within the bound, else the one that misses least.
fn accurate_svd(b: &DMatrix<f64>) -> Svd {
    let bound = 1e-10 * b.amax().max(1.0);
    let mut best: Option<(f64, Svd)> = None;
    for k in 0..SVD_ORDERS {
        let s = svd_in_order(b, k);
        let e = reconstruction_miss(b, &s);
        if e <= bound {
            return s;
        }
        if best.as_ref().is_none_or(|(m, _)| e < *m) {
            best = Some((e, s));
        }
    }
    best.map(|(_, s)| s).expect("at least one order")
}

type Svd = nalgebra::SVD<f64, nalgebra::Dyn, nalgebra::Dyn>;

/// The orders [`svd_in_order`] tries: as given, transposed, rows reversed, columns reversed.
const SVD_ORDERS: usize = 4;

/// max |UΣVᵀ − B| (∞ without factors).
fn reconstruction_miss(b: &DMatrix<f64>, s: &Svd) -> f64 {
    match (&s.u, &s.v_t) {
        (Some(u), Some(v_t)) => (u * DMatrix::from_diagonal(&s.singular_values) * v_t - b).amax(),
        _ => f64::INFINITY,
    }
}

/// The SVD of `b` computed on `b` in order `k` of [`SVD_ORDERS`], its factors put back in
/// `b`'s order (a transpose swaps U and V; a reversal P, P = Pᵀ, moves to U's rows or Vᵀ's
/// columns): exact, so each is an SVD of `b` itself.
fn svd_in_order(b: &DMatrix<f64>, k: usize) -> Svd {
    let reverse_rows =
        |m: &DMatrix<f64>| DMatrix::from_fn(m.nrows(), m.ncols(), |i, j| m[(m.nrows() - 1 - i, j)]);
    let reverse_cols =
        |m: &DMatrix<f64>| DMatrix::from_fn(m.nrows(), m.ncols(), |i, j| m[(i, m.ncols() - 1 - j)]);
    match k {
        0 => b.clone().svd(true, true),
        1 => {
            let t = b.transpose().svd(true, true);
            Svd {
                u: t.v_t.as_ref().map(|v_t| v_t.transpose()),
                v_t: t.u.as_ref().map(|u| u.transpose()),
                singular_values: t.singular_values,
            }
        }
        2 => {
            let r = reverse_rows(b).svd(true, true);
            Svd {
                u: r.u.as_ref().map(reverse_rows),
                v_t: r.v_t,
                singular_values: r.singular_values,
            }
        }
        _ => {
            let c = reverse_cols(b).svd(true, true);
            Svd {
                u: c.u,
                v_t: c.v_t.as_ref().map(reverse_cols),
                singular_values: c.singular_values,
            }
        }
    }
}

/// How far a solution is from the constrained equations at `state`: the largest entry of
/// A ν̇ − b [m/s², rad/s²] and of M_i q̈_i − Q_i − J_iᵀλ_i [N, N·m] over the robots (λ_i = −the
/// grasp's wrench on the object). The tests' independent check of either solve.
pub fn residuals(
    cm: &TeamModel,
    state: &TeamState,
    tau: &[DVector<f64>],
    stab: Option<Baumgarte>,
    sol: &UkSolution,
) -> (f64, f64) {
    let nu_o = stack(&sol.a_o, &sol.alpha_o);
    let mut scratch = SolveScratch::default();
    let blocks = scratch.blocks(cm, state, tau, stab);
    blocks
        .iter()
        .enumerate()
        .fold((0.0, 0.0), |(rc, rd), (i, bl)| {
            let g = &sol.grasp[i];
            let lambda = -stack(&g.force, &g.couple);
            let c =
                &bl.j * &sol.qdd[i] + DVector::from_column_slice((bl.c * nu_o - bl.b).as_slice());
            let lam = DVector::from_column_slice(lambda.as_slice());
            let d = &bl.m * &sol.qdd[i] - &bl.q - bl.j.transpose() * lam;
            (rc.max(c.amax()), rd.max(d.amax()))
        })
}

/// [`solve`] by the dense route: the whole chain's M = L Lᵀ, the SVD of A L⁻ᵀ (its rank and
/// singular values reported), the pseudo-inverse. The reference the structured solve is
/// tested against, and its fallback at singular configurations.
pub fn solve_dense(
    cm: &TeamModel,
    state: &TeamState,
    tau: &[DVector<f64>],
    f_h: &Vec3,
    stab: Option<Baumgarte>,
) -> UkSolution {
    let mut scratch = SolveScratch::default();
    let blocks = scratch.blocks(cm, state, tau, stab);
    dense(blocks, &object_block(cm, state, f_h))
}

fn dense(blocks: &[RobotBlock], (m_o, q_o): &(Matrix6<f64>, Vec6)) -> UkSolution {
    let nr = blocks.len();
    // Robot i's columns start at offsets[i] (a team may mix robots of different sizes).
    let sizes: Vec<usize> = blocks.iter().map(|b| b.m.nrows()).collect();
    let offsets: Vec<usize> = sizes
        .iter()
        .scan(0, |at, &n| {
            let o = *at;
            *at += n;
            Some(o)
        })
        .collect();
    let obj: usize = sizes.iter().sum();
    let dim = obj + 6;
    let rows = 6 * nr;
    let mut m = DMatrix::zeros(dim, dim);
    let mut q = DVector::zeros(dim);
    let mut a_mat = DMatrix::zeros(rows, dim);
    let mut b = DVector::zeros(rows);
    for (i, bl) in blocks.iter().enumerate() {
        let (off, n) = (offsets[i], sizes[i]);
        m.view_mut((off, off), (n, n)).copy_from(&bl.m);
        q.rows_mut(off, n).copy_from(&bl.q);
        a_mat.view_mut((6 * i, off), (6, n)).copy_from(&bl.j);
        a_mat.view_mut((6 * i, obj), (6, 6)).copy_from(&bl.c);
        b.rows_mut(6 * i, 6).copy_from(&bl.b);
    }
    m.view_mut((obj, obj), (6, 6)).copy_from(m_o);
    q.rows_mut(obj, 6).copy_from(q_o);
    let max_sep = max_separation(blocks);
    // A mass matrix that is not positive definite (a state gone non-finite, an unphysical
    // model) has no solution: the result is then non-finite, and the engine's finite check
    // stops the run naming the tick, instead of a panic here.
    let Some(chol) = m.clone().cholesky() else {
        return UkSolution::non_finite(&sizes, rows, max_sep);
    };
    let a_free = chol.solve(&q);
    // A L⁻ᵀ = (L⁻¹ Aᵀ)ᵀ.
    let l = chol.l();
    let Some(l_inv_at) = l.solve_lower_triangular(&a_mat.transpose()) else {
        return UkSolution::non_finite(&sizes, rows, max_sep);
    };
    let b_mat = l_inv_at.transpose();
    let svd = accurate_svd(&b_mat);
    let smax = svd.singular_values.max();
    let tol = smax * 1e-10 * rows.max(dim) as f64;
    let rank = svd.singular_values.iter().filter(|&&s| s > tol).count();
    let smin = svd.singular_values.min();
    let rhs = &b - &a_mat * &a_free;
    let (Ok(y), Ok(pinv)) = (svd.solve(&rhs, tol), svd.pseudo_inverse(tol)) else {
        return UkSolution::non_finite(&sizes, rows, max_sep);
    };
    // q̈ = a + L⁻ᵀ y.
    let Some(corr) = l.transpose().solve_upper_triangular(&y) else {
        return UkSolution::non_finite(&sizes, rows, max_sep);
    };
    let acc = &a_free + &corr;
    // With y = (A L⁻ᵀ)⁺ rhs, Aᵀλ = L y, so λ = ((A L⁻ᵀ)ᵀ)⁺ y.
    let lambda = pinv.transpose() * &y;
    let grasp = blocks
        .iter()
        .enumerate()
        .map(|(i, bl)| JointWrench {
            force: -Vec3::new(lambda[6 * i], lambda[6 * i + 1], lambda[6 * i + 2]),
            couple: -Vec3::new(lambda[6 * i + 3], lambda[6 * i + 4], lambda[6 * i + 5]),
            point: bl.point,
        })
        .collect();
    UkSolution {
        qdd: (0..nr)
            .map(|i| acc.rows(offsets[i], sizes[i]).into_owned())
            .collect(),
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Every order of [`svd_in_order`] is an SVD of the matrix itself: its factors reconstruct
    /// it and are orthonormal, and the singular values are the same, for a wide and a tall
    /// matrix like the dense route's A L⁻ᵀ.
    #[test]
    fn each_order_of_the_svd_is_an_svd_of_the_matrix() {
        for (r, c) in [(7, 10), (10, 7)] {
            let b = DMatrix::from_fn(r, c, |i, j| {
                ((i * 7 + j * 13 + i * j) % 17) as f64 / 8.0 - 1.0
            });
            let reference = svd_in_order(&b, 0).singular_values;
            for k in 0..SVD_ORDERS {
                let s = svd_in_order(&b, k);
                let (u, v_t) = (s.u.as_ref().unwrap(), s.v_t.as_ref().unwrap());
                let miss = reconstruction_miss(&b, &s);
                let orth_u = (u.transpose() * u - DMatrix::identity(u.ncols(), u.ncols())).amax();
                let orth_v =
                    (v_t * v_t.transpose() - DMatrix::identity(v_t.nrows(), v_t.nrows())).amax();
                let mut sv = s.singular_values.as_slice().to_vec();
                let mut sr = reference.as_slice().to_vec();
                sv.sort_by(f64::total_cmp);
                sr.sort_by(f64::total_cmp);
                let dsv = sv
                    .iter()
                    .zip(&sr)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max);
                println!(
                    "{r} × {c}, order {k}: ‖UΣVᵀ − B‖ {miss:.1e}, ‖UᵀU − I‖ {orth_u:.1e}, \
                     ‖VᵀV − I‖ {orth_v:.1e}, σ against order 0 {dsv:.1e} (limits 1e-12)"
                );
                assert!(miss < 1e-12 && orth_u < 1e-12 && orth_v < 1e-12 && dsv < 1e-12);
            }
        }
    }
}
