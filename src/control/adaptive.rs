//! The distributed adaptive low-level law, eqs. (41)–(47), realised in joint space (docs/method.md,
//! "The adaptive law (41)–(47), as built") so that the adaptation stays linear in the parameters.
//!
//! Per robot i, with x_i the pose of Σ_h through its own chain (orientation differences by
//! the log map), x̂_v its estimate of the object trajectory and x_j, ẋ_j its neighbours':
//! e_x = (x̂_v − x_i) + k_c ∫Σ_j(x_j − x_i) (42); Δ̂u_f = k_f ∫(h_int^d − ĥ_int,i) (44);
//! ζ = ẋ̂_v + k_c Σ_j(x_j − x_i) + k_p e_x, ρ = ζ + k_fv Δ̂u_f, s = ρ − ẋ_i (43).
//! Joint references: q̇_r = J⁺ρ + (I − J⁺J)q̇₀ with a damped pseudo-inverse and the posture
//! task q̇₀ = −k₀(q − q_home); q̈_r its time derivative (J̇⁺ and the projector's derivative by
//! a backward difference over the tick), scaled with q̇_r to the joint speed limits;
//! s_q = q̇_r − q̇ (so J s_q = s away from singularities).
//! τ = Y(q, q̇, q̇_r, q̈_r)π̂ + Jᵀ(K_s s + Δu) + d₀ N_dynᵀ s_q with (46)
//! Δu = κ s + h_int^d + Δ̂u_f + (1/N)h_i + (1/N)θ_i − (1/N)^iĥ_h, and π̂̇ = K_π⁻¹Yᵀs_q (47).
//!
//! The redundancy (the paper leaves it open): a posture task q̇₀ in the null space of q̇_r, and
//! null-space damping d₀ N_dynᵀ s_q through the dynamically consistent projector
//! ([`dynamically_consistent_null_torque`]), which leaves the task and the grasp untouched.
//!
//! Choices (documented, not the paper's): κ is constant (`gains.kappa`, the paper's bounded
//! κ_i(t) at its bound); K_π⁻¹ is diagonal, `gains.k_pi_inv` times each parameter's squared
//! scale ([`adaptation_gains`]); Δ̂u_f enters Δu as in (46) and ρ with the weight k_fv
//! (`gains.k_f_velocity`, m/(N·s)) instead of the paper's 1 (a force integral in N·s added to a
//! velocity); term c is the measured one (`external_share = "measured"`) through a low-pass
//! (`external_share_filter_s`) or the object model's (`"model"`). Each departure fails at the
//! letter in `tests/adaptive.rs` (`the_letter_fails_where_the_study_departs_from_it`; the
//! results in docs/study.md).

use nalgebra::{DMatrix, DVector};
use rand::Rng;

use super::agent::{Belief, LawTerms, LocalSensors};
use super::trajectory_observer::Chi;
use super::wrench_observer::WrenchEstimates;
use crate::math::{Mat6, Quat, Vec3, Vec6, gram_6, orientation_error, stack};
use crate::model::kinematics::{FrameState, Kinematics};
use crate::model::regressor::{
    PARAMS_PER_BODY, ReferencePass, parameters, regressor_products_into,
};

/// The adaptive low-level law (41)–(47) (keys of `[gains]`; defaults: Table 2 where it gives
/// them, docs/study.md for the rest).
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct AdaptiveGains {
    /// Internal-wrench integral gain k_f (eq. 41).
    pub k_f: f64,
    /// Synchronisation gain k_c (eq. 42).
    pub k_c: f64,
    /// Tracking gain k_p (eq. 43) [1/s]. Unset: the paper's position stiffness κ·k_p = 800 N/m
    /// per robot kept at the derived κ, within the velocity loop's bandwidth (docs/robots.md,
    /// "Derived gains").
    pub k_p: Option<f64>,
    /// Velocity-error gain K_s (eq. 45), scalar times I₆.
    pub k_s: f64,
    /// The adaptive law's parameter update (47) on or off.
    pub adaptation: bool,
    /// K_π⁻¹ of (47): `k_pi_inv` times each parameter's squared scale (see
    /// `control::adaptive::adaptation_gains`).
    pub k_pi_inv: f64,
    /// The robust gain κ of (46) [N·s/m], held constant at its bound (not in Table 2). Unset:
    /// derived from the team's closed-chain inertia and dt, at most the study's 800
    /// (docs/robots.md, "Derived gains"; the study's 800 against 300: docs/study.md).
    pub kappa: Option<f64>,
    /// Weight of Δ̂u_f in the velocity reference ρ of (43) [m/(N·s)] (0: only in Δu).
    pub k_f_velocity: f64,
    /// Time constant of the low-pass on term c of (46), the measured external share [s]:
    /// unfiltered, that unit-gain wrench feedback through the rigid grasps, one tick late,
    /// oscillates and saturates the joints (`tests/adaptive.rs`, a fast filter fails).
    pub external_share_filter_s: f64,
    /// Term c of (46): `measured` ((h_i + θ_i − ^iĥ_h)/N, the paper's) or `model` ((1/N)·the
    /// object's wrench for ẍ̂_v from its model).
    pub external_share: ExternalShare,
    /// With `external_share = "model"`: subtract (1/N)·^iĥ_h from term c through a low-pass of
    /// this time constant [s] (0: not at all; a fast filter closes the loop through ^iĥ_h
    /// without margin).
    pub human_share_filter_s: f64,
    /// k₀ of the null-space posture velocity q̇₀ = −k₀ (q − q_home) in
    /// q̇_r = J⁺ρ + (I − J⁺J) q̇₀ [1/s]: it keeps each 8-DOF robot near its initial
    /// configuration.
    pub null_posture_gain: f64,
    /// The null-space damping d₀ of τ, d₀ N_dynᵀ s_q [N·m·s/rad, N·s/m]: it damps the
    /// self-motion the task-space terms do not see. Unset: derived from each robot's
    /// null-space inertia and dt, at most 50 (docs/robots.md, "Derived gains").
    pub null_damping: Option<f64>,
    /// λ of the damped pseudo-inverse J⁺ = Jᵀ (J Jᵀ + λ I)⁻¹ [m², rad²]: it bounds q̇_r near a
    /// singular configuration and is negligible elsewhere.
    pub pinv_damping: f64,
}

impl Default for AdaptiveGains {
    fn default() -> Self {
        AdaptiveGains {
            k_f: 0.5,
            k_c: 1.0,
            k_p: None,
            k_s: 1.0,
            adaptation: true,
            k_pi_inv: 1e-3,
            kappa: None,
            k_f_velocity: 0.0,
            external_share_filter_s: 0.02,
            external_share: ExternalShare::Measured,
            human_share_filter_s: 0.0,
            null_posture_gain: 2.0,
            null_damping: None,
            pinv_damping: 1e-4,
        }
    }
}

impl AdaptiveGains {
    /// Its keys' ranges (`scene::validate` names a refusal `gains.<field>`).
    pub fn check(&self) -> crate::checks::Checked {
        crate::check_fields!(self;
        positive: [pinv_damping];
        non_negative: [
            k_f,
            human_share_filter_s,
            k_c,
            k_s,
            k_pi_inv,
            k_f_velocity,
            null_posture_gain,
            external_share_filter_s,
        ];
        non_negative_if_set: [kappa, null_damping, k_p])
    }
}

crate::choice! {
    /// Term c of (46) (`gains.external_share`): the measured share (h_i + θ_i − ^iĥ_h)/N, the
    /// paper's, or (1/N)·the object's wrench for ẍ̂_v from its model.
    pub enum ExternalShare {
        Measured = "measured",
        Model = "model",
    }
}

/// x_a − x_i for a pose `a` as `[p; rotation vector]` and the robot's own pose
/// (position, orientation): position difference and log map.
fn pose_difference_to(a: &Vec6, p_i: &Vec3, q_i: &Quat) -> Vec6 {
    let q_a = Quat::from_scaled_axis(a.fixed_rows::<3>(3).into_owned());
    stack(&(a.fixed_rows::<3>(0) - p_i), &orientation_error(&q_a, q_i))
}

/// The floors of a body's natural scales in [`adaptation_gains`]: a massless or point-like
/// link in the robot's estimate still gets a finite, physical rate [kg, m].
pub const MIN_SCALE_MASS_KG: f64 = 1e-3;
pub const MIN_SCALE_LENGTH_M: f64 = 0.05;

/// The diagonal of K_π⁻¹ for (47): `k` times the square of each parameter's natural scale
/// in the robot's own estimate (body b of mass m and length ℓ = max(|c|, radius of gyration,
/// 5 cm): m for the mass, m ℓ for the first moments, m ℓ² for the inertias; 1 N·m·s for the
/// friction). A uniform K_π⁻¹ moves a 0.01 kg·m² inertia as fast as a 300 kg mass: the small
/// parameters become unphysical within seconds and the update drifts. With this
/// scaling the relative rate π̂̇_k / scale_k = k (Y_k scale_k) s is the same for all, so `k`
/// has units 1/(J·rad) whatever the link.
pub fn adaptation_gains(estimate: &crate::model::Model, k: f64) -> DVector<f64> {
    let n = estimate.ndof();
    let mut gain = DVector::from_element(PARAMS_PER_BODY * n + n, k);
    for (b, body) in estimate.bodies.iter().enumerate() {
        let m = body.mass.max(MIN_SCALE_MASS_KG);
        let gyration = (body.inertia.trace() / m).sqrt();
        let l = body.com.norm().max(gyration).max(MIN_SCALE_LENGTH_M);
        let scales = [
            m,
            m * l,
            m * l,
            m * l,
            m * l * l,
            m * l * l,
            m * l * l,
            m * l * l,
            m * l * l,
            m * l * l,
        ];
        for (j, sc) in scales.iter().enumerate() {
            gain[PARAMS_PER_BODY * b + j] = k * sc * sc;
        }
    }
    gain
}

/// `model` with a uniform ±`e` error on every link's mass, centre-of-mass coordinates and
/// inertia diagonal (about the COM, link axes; the off-diagonal entries follow as
/// I ← D I D with D = diag(√(1 + ε))). Perturbing the physical quantities keeps the estimate
/// physically consistent: perturbing the ten joint-frame parameters independently can make
/// the inertia about the COM indefinite (links whose I_O is mostly m c²; 19 of 160 links at
/// ±30 %, `tests/model.rs`), and an indefinite estimate drives the law's torques to saturation.
pub fn perturbed_model(
    model: &crate::model::Model,
    e: f64,
    rng: &mut impl Rng,
) -> crate::model::Model {
    let mut factor = || {
        if e > 0.0 {
            1.0 + rng.random_range(-e..e)
        } else {
            1.0
        }
    };
    let mut estimate = model.clone();
    for body in &mut estimate.bodies {
        body.mass *= factor();
        body.com = body.com.map(|c| c * factor());
        let d =
            crate::math::Mat3::from_diagonal(&crate::math::Vec3::from_fn(|_, _| factor().sqrt()));
        body.inertia = d * body.inertia * d;
    }
    estimate
}

/// N_dynᵀ τ₀ = τ₀ − Jᵀ Λ J M⁻¹ τ₀ with Λ = (J M⁻¹ Jᵀ)⁻¹ (Khatib's dynamically consistent
/// null-space projection): the part of the joint torque τ₀ that causes no acceleration of the
/// task, J M⁻¹ N_dynᵀ τ₀ = 0, and that removes any task wrench, N_dynᵀ Jᵀ w = 0. `None` if M
/// (n × n) or Λ (6 × 6) is not positive definite.
pub fn dynamically_consistent_null_torque(
    m: &DMatrix<f64>,
    j: &DMatrix<f64>,
    tau0: &DVector<f64>,
) -> Option<DVector<f64>> {
    let mut ws = Projection::new(m.nrows());
    ws.m.copy_from(m);
    let mut out = DVector::zeros(m.nrows());
    ws.null_torque(j, tau0, &mut out).then_some(out)
}

/// Room for [`dynamically_consistent_null_torque`] (n = the robot's DOF), reused each tick.
struct Projection {
    /// M (n × n), overwritten by its Cholesky factor L (M = L Lᵀ, lower triangle).
    m: DMatrix<f64>,
    /// B = L⁻¹ Jᵀ (n × 6) and b = L⁻¹ τ₀ (n).
    b_jt: DMatrix<f64>,
    b_tau: DVector<f64>,
}

impl Projection {
    fn new(n: usize) -> Self {
        Projection {
            m: DMatrix::zeros(n, n),
            b_jt: DMatrix::zeros(n, 6),
            b_tau: DVector::zeros(n),
        }
    }

    /// N_dynᵀ τ₀ for the M in `self.m` into `out`; false (and `out` untouched) if M or Λ is
    /// not positive definite. With M = L Lᵀ, B = L⁻¹Jᵀ and b = L⁻¹τ₀: J M⁻¹ Jᵀ = BᵀB and
    /// J M⁻¹ τ₀ = Bᵀb, so N_dynᵀ τ₀ = τ₀ − Jᵀ (BᵀB)⁻¹ Bᵀb, with one triangular solve per
    /// column and no inverse formed. An 8-DOF robot (the paper's mobile Smart SiX) takes the
    /// same steps on stack matrices of fixed size, which the compiler unrolls.
    fn null_torque(
        &mut self,
        j: &DMatrix<f64>,
        tau0: &DVector<f64>,
        out: &mut DVector<f64>,
    ) -> bool {
        if self.m.nrows() == 8 {
            return Self::null_torque_8(&self.m, j, tau0, out);
        }
        self.null_torque_any(j, tau0, out)
    }

    /// [`Self::null_torque`] with n = 8.
    fn null_torque_8(
        m: &DMatrix<f64>,
        j: &DMatrix<f64>,
        tau0: &DVector<f64>,
        out: &mut DVector<f64>,
    ) -> bool {
        use nalgebra::{SMatrix, SVector};
        let m = SMatrix::<f64, 8, 8>::from_column_slice(m.as_slice());
        let Some(chol) = m.cholesky() else {
            return false;
        };
        let l = chol.l_dirty();
        let mut b_jt = SMatrix::<f64, 6, 8>::from_column_slice(j.as_slice()).transpose();
        let mut b_tau = SVector::<f64, 8>::from_column_slice(tau0.as_slice());
        // The factor's diagonal is positive (Cholesky succeeded): the solves cannot fail.
        l.solve_lower_triangular_mut(&mut b_jt);
        l.solve_lower_triangular_mut(&mut b_tau);
        let gram = gram_6(b_jt.transpose().as_slice());
        let bt_b: Vec6 = b_jt.tr_mul(&b_tau);
        let Some(w) = gram.cholesky().map(|c| c.solve(&bt_b)) else {
            return false;
        };
        out.copy_from(tau0);
        out.gemv_tr(-1.0, j, &w, 1.0);
        true
    }

    /// [`Self::null_torque`] for any n, in the workspace.
    fn null_torque_any(
        &mut self,
        j: &DMatrix<f64>,
        tau0: &DVector<f64>,
        out: &mut DVector<f64>,
    ) -> bool {
        let n = self.m.nrows();
        let m = std::mem::replace(&mut self.m, DMatrix::zeros(0, 0));
        let Some(chol) = m.cholesky() else {
            self.m = DMatrix::zeros(n, n);
            return false;
        };
        self.m = chol.unpack_dirty();
        j.transpose_to(&mut self.b_jt);
        self.b_tau.copy_from(tau0);
        // The factor's diagonal is positive (Cholesky succeeded): the solves cannot fail.
        self.m.solve_lower_triangular_mut(&mut self.b_jt);
        self.m.solve_lower_triangular_mut(&mut self.b_tau);
        let mut gram = Mat6::zeros();
        gram.gemm_tr(1.0, &self.b_jt, &self.b_jt, 0.0);
        let mut bt_b = Vec6::zeros();
        bt_b.gemv_tr(1.0, &self.b_jt, &self.b_tau, 0.0);
        let Some(w) = gram.cholesky().map(|c| c.solve(&bt_b)) else {
            return false;
        };
        out.copy_from(tau0);
        out.gemv_tr(-1.0, j, &w, 1.0);
        true
    }
}

/// A neighbour's pose and twist as its last message gave them, and that message's age.
#[derive(Clone, Copy, Debug)]
pub struct NeighbourState {
    /// Σ_h through neighbour j's chain when it sent: position [m] and orientation, world.
    pub position: Vec3,
    pub rotation: Quat,
    /// Its twist `[v; ω]` [m/s, rad/s], world.
    pub xd: Vec6,
    /// How long ago it was sent [s].
    pub age_s: f64,
}

impl NeighbourState {
    /// x_j − x_i now, for the robot's own pose (p_i, q_i): the message's pose carried forward
    /// by its age with ẋ_j to first order. The rotation part is log(q_j q_iᵀ) + ω_j·age, the
    /// first-order change of the relative rotation, which is small (both robots see the same
    /// frame Σ_h), so no exponential of the aged pose is needed.
    fn difference_to(&self, p_i: &Vec3, q_i: &Quat) -> Vec6 {
        stack(
            &(self.position + self.xd.fixed_rows::<3>(0) * self.age_s - p_i),
            &(orientation_error(&self.rotation, q_i) + self.xd.fixed_rows::<3>(3) * self.age_s),
        )
    }
}

/// The adaptive law's per-tick quantities, allocated once (n = the robot's DOF).
struct Workspace {
    /// The damped pseudo-inverse J⁺ = Jᵀ A⁻¹, A = J Jᵀ + εI, is never formed: it is applied
    /// as Jᵀ times a solve with A's Cholesky factor, and N = I − J⁺J as v − J⁺(J v). The
    /// previous tick's J (6 × n) and factor of A give J̇⁺ and Ṅ for q̈_r; `None` before the
    /// first tick.
    j_prev: DMatrix<f64>,
    a_prev: Option<nalgebra::Cholesky<f64, nalgebra::U6>>,
    /// q̇_r, q̈_r, s_q, the posture term k₀(q − q_home), the damping torque d₀ s_q and its
    /// dynamically consistent projection (n).
    qd_r: DVector<f64>,
    qdd_r: DVector<f64>,
    s_q: DVector<f64>,
    posture: DVector<f64>,
    damping: DVector<f64>,
    scratch: DVector<f64>,
    /// Y π̂ (n), Yᵀ s_q (11 n) and the torques τ (n).
    y_pi: DVector<f64>,
    yt_s: DVector<f64>,
    tau: DVector<f64>,
    /// The modified Newton–Euler pass of the regressor products.
    pass: ReferencePass,
    /// CRBA's composite inertias, and M̂ with the projection's room.
    ic: Vec<crate::math::RigidInertia>,
    projection: Projection,
}

impl Workspace {
    fn new(n: usize) -> Self {
        Workspace {
            j_prev: DMatrix::zeros(6, n),
            a_prev: None,
            qd_r: DVector::zeros(n),
            qdd_r: DVector::zeros(n),
            s_q: DVector::zeros(n),
            posture: DVector::zeros(n),
            damping: DVector::zeros(n),
            scratch: DVector::zeros(n),
            y_pi: DVector::zeros(n),
            yt_s: DVector::zeros(PARAMS_PER_BODY * n + n),
            tau: DVector::zeros(n),
            pass: ReferencePass::new(n),
            ic: Vec::with_capacity(n),
            projection: Projection::new(n),
        }
    }
}

pub struct AdaptiveLaw {
    /// The robot's initial model estimate (its belief), for the mass matrix of the null-space
    /// projection.
    estimate: crate::model::Model,
    /// π̂ (11 n).
    pub pi_hat: DVector<f64>,
    adapt: bool,
    /// The diagonal of K_π⁻¹ (11 n), see [`adaptation_gains`].
    gain: DVector<f64>,
    kappa: f64,
    k_s: f64,
    k_c: f64,
    k_p: f64,
    k_f: f64,
    k_fv: f64,
    /// k₀ and d of the null-space terms, λ of J⁺ (`AdaptiveGains`).
    k_null: f64,
    d_null: f64,
    pinv_damping: f64,
    q_home: DVector<f64>,
    /// ∫Σ_j(x_j − x_i) and Δ̂u_f.
    sync_integral: Vec6,
    pub du_f: Vec6,
    /// The task-space terms of the last tick, for plots.
    pub terms: LawTerms,
    /// q̇_r was scaled down to the joint speed limits at the last tick.
    pub velocity_limited: bool,
    /// Room for each tick's joint-space quantities (nothing is allocated per tick).
    ws: Workspace,
    /// Term c of (46); the measured one is low-pass filtered with time constant `c_filter_s`.
    c_term: Vec6,
    c_filter_s: f64,
    /// ^iĥ_h through the low-pass of time constant `human_filter_s` (0: not used).
    human_share: Vec6,
    human_filter_s: f64,
    /// Term c from the object model instead of the measurements (`gains.external_share`).
    model_share: bool,
}

impl AdaptiveLaw {
    /// Robot `belief.id`'s law, starting from its own dynamics estimate.
    pub fn new(gains: &AdaptiveGains, belief: &Belief) -> Self {
        let g = gains;
        let estimate = belief.dynamics_estimate.clone();
        let pi_hat = parameters(&estimate, belief.joint_friction);
        let gain = adaptation_gains(&estimate, g.k_pi_inv);
        AdaptiveLaw {
            estimate,
            pi_hat,
            adapt: g.adaptation,
            gain,
            // Setup resolves κ, k_p and d₀ for the robot (`setup::loop_gains`); unset only in a
            // law built by hand, which then gets the derivation's caps.
            kappa: g.kappa.unwrap_or(crate::model::derive::KAPPA_CAP),
            k_s: g.k_s,
            k_c: g.k_c,
            k_p: g.k_p.unwrap_or(crate::model::derive::K_P_TABLE2),
            k_f: g.k_f,
            k_fv: g.k_f_velocity,
            k_null: g.null_posture_gain,
            d_null: g
                .null_damping
                .unwrap_or(crate::model::derive::NULL_DAMPING_CAP),
            pinv_damping: g.pinv_damping,
            q_home: DVector::from_column_slice(&belief.q_initial),
            sync_integral: Vec6::zeros(),
            du_f: Vec6::zeros(),
            terms: LawTerms::default(),
            velocity_limited: false,
            ws: Workspace::new(belief.model.ndof()),
            c_term: Vec6::zeros(),
            c_filter_s: g.external_share_filter_s,
            human_share: Vec6::zeros(),
            human_filter_s: g.human_share_filter_s,
            model_share: g.external_share == ExternalShare::Model,
        }
    }

    /// Joint torques for this tick, from the robot's kinematic pass `k` at (q, q̇) and its
    /// operational frame on it; a view of the law's own buffer (n).
    #[allow(clippy::too_many_arguments)]
    pub fn torques(
        &mut self,
        belief: &Belief,
        sensors: &LocalSensors,
        k: &Kinematics,
        frame: &FrameState,
        chi: &Chi,
        neighbours: &[NeighbourState],
        est: &WrenchEstimates,
        h_int_desired: &Vec6,
    ) -> &DVector<f64> {
        let dt = belief.dt_s;
        let (rho, rho_d) = self.task_reference(dt, frame, chi, neighbours, est, h_int_desired);
        let s = rho - frame.twist;
        if !self.joint_reference(belief, sensors, frame, &rho, &rho_d) {
            self.ws.tau.fill(0.0);
            return &self.ws.tau;
        }
        let ws = &mut self.ws;
        ws.s_q.copy_from(&ws.qd_r);
        ws.s_q -= &sensors.qd;
        // Y π̂ for the torques and Yᵀ s_q for the update (47), without forming Y.
        regressor_products_into(
            &belief.model,
            k,
            ws.qd_r.as_slice(),
            ws.qdd_r.as_slice(),
            &self.pi_hat,
            &ws.s_q,
            &mut ws.pass,
            &mut ws.y_pi,
            &mut ws.yt_s,
        );
        self.external_share(belief, sensors, frame, chi, est);
        let du = self.kappa * s + h_int_desired + self.du_f + self.c_term;
        self.terms = LawTerms {
            s,
            feedback: (self.k_s + self.kappa) * s,
            du_f: self.du_f,
            share: self.c_term,
            kappa: self.kappa,
        };
        let task = self.k_s * s + du;
        let ws = &mut self.ws;
        let j = &frame.jacobian;
        ws.tau.copy_from(&ws.y_pi);
        ws.tau.gemv_tr(1.0, j, &task, 1.0);
        // Null-space damping d₀ N_dynᵀ s_q through the dynamically consistent projector
        // N_dynᵀ = I − Jᵀ Λ J M̂⁻¹ (Λ = (J M̂⁻¹ Jᵀ)⁻¹, M̂ from the robot's own model estimate;
        // none if M̂ or Λ is not invertible): its torques cause no task-space acceleration.
        // The plain projector I − J⁺J does not decouple: damping the null-space velocity
        // through it leaks into the grasp as internal wrench. The estimate's joints are the
        // URDF's, so the robot's own kinematic pass serves its M̂.
        crate::model::dynamics::crba_into(&self.estimate, k, &mut ws.ic, &mut ws.projection.m);
        ws.damping.copy_from(&ws.s_q);
        ws.damping *= self.d_null;
        if ws.projection.null_torque(j, &ws.damping, &mut ws.scratch) {
            ws.tau += &ws.scratch;
        }
        if self.adapt {
            // Over the storage's slices: nalgebra's matrix iterators step by strides.
            for ((p, y), g) in self
                .pi_hat
                .as_mut_slice()
                .iter_mut()
                .zip(ws.yt_s.as_slice())
                .zip(self.gain.as_slice())
            {
                *p += y * g * dt;
            }
        }
        &self.ws.tau
    }

    /// The task-space reference (42)–(44): ρ and ρ̇ from χ_v, the neighbours'
    /// synchronisation and the internal-wrench integral Δ̂u_f (updated here).
    fn task_reference(
        &mut self,
        dt: f64,
        frame: &FrameState,
        chi: &Chi,
        neighbours: &[NeighbourState],
        est: &WrenchEstimates,
        h_int_desired: &Vec6,
    ) -> (Vec6, Vec6) {
        let (p_i, q_i) = (frame.pose.translation.vector, frame.pose.rotation);
        let xd_i = frame.twist;
        let sync: Vec6 = neighbours
            .iter()
            .map(|nb| nb.difference_to(&p_i, &q_i))
            .sum();
        let sync_d: Vec6 = neighbours.iter().map(|nb| nb.xd - xd_i).sum();
        self.sync_integral += dt * sync;
        let e_int = h_int_desired - est.internal;
        self.du_f += dt * self.k_f * e_int;
        let e_x = pose_difference_to(&chi[0], &p_i, &q_i) + self.k_c * self.sync_integral;
        // Δ̂u_f is an integral of a force: in the velocity reference ρ it enters through the
        // admittance `k_fv` [m/(N·s)] (the paper adds it with unit weight, which in SI turns an
        // integral of a few N·s into metres per second: `tests/adaptive.rs` shows it failing).
        let rho = chi[1] + self.k_c * sync + self.k_p * e_x + self.k_fv * self.du_f;
        let rho_d = chi[2]
            + self.k_c * sync_d
            + self.k_p * (chi[1] - xd_i + self.k_c * sync)
            + self.k_fv * self.k_f * e_int;
        (rho, rho_d)
    }

    /// The joint reference q̇_r, q̈_r for ρ, ρ̇ (damped pseudo-inverse, posture in the null
    /// space), within the URDF's speed limits, into the workspace with J⁺ and N. False when
    /// J Jᵀ is not positive definite.
    fn joint_reference(
        &mut self,
        belief: &Belief,
        sensors: &LocalSensors,
        frame: &FrameState,
        rho: &Vec6,
        rho_d: &Vec6,
    ) -> bool {
        let dt = belief.dt_s;
        let ws = &mut self.ws;
        let j = &frame.jacobian;
        let jjt = gram_6(j.as_slice()) + Mat6::identity() * self.pinv_damping;
        let Some(a) = jjt.cholesky() else {
            return false;
        };
        // p = k₀(q − q_home), the posture term.
        ws.posture.copy_from(&sensors.q);
        ws.posture -= &self.q_home;
        ws.posture *= self.k_null;
        let mut j_p = Vec6::zeros();
        j_p.gemv(1.0, j, &ws.posture, 0.0);
        // q̇_r = J⁺ρ − N p = Jᵀ A⁻¹ (ρ + J p) − p.
        ws.qd_r.copy_from(&ws.posture);
        ws.qd_r.gemv_tr(1.0, j, &a.solve(&(rho + j_p)), -1.0);
        // q̈_r = d/dt q̇_r = J̇⁺ρ + J⁺ρ̇ − Ṅp − N k₀q̇, with J̇⁺ and Ṅ by a backward difference
        // over the tick (the common J⁺(ρ̇ − J̇q̇) drops them, and on a moving redundant arm
        // the dropped terms are a tracking error). Written with J⁺ applied, not formed:
        //   q̈_r = Jᵀ A⁻¹ [ρ̇ + (ρ + J p)/dt + k₀ J q̇] − J₋ᵀ A₋⁻¹ (ρ + J₋ p)/dt − k₀ q̇,
        // J₋, A₋ the previous tick's. The first tick uses J⁺(ρ̇ − J̇q̇) − N k₀q̇.
        let mut j_qd = Vec6::zeros();
        j_qd.gemv(1.0, j, &sensors.qd, 0.0);
        ws.qdd_r.copy_from(&sensors.qd);
        let now = match &ws.a_prev {
            Some(a_prev) => {
                let mut jp_p = Vec6::zeros();
                jp_p.gemv(1.0, &ws.j_prev, &ws.posture, 0.0);
                ws.qdd_r.gemv_tr(
                    -1.0 / dt,
                    &ws.j_prev,
                    &a_prev.solve(&(rho + jp_p)),
                    -self.k_null,
                );
                rho_d + (rho + j_p) / dt + self.k_null * j_qd
            }
            None => {
                ws.qdd_r *= -self.k_null;
                rho_d - frame.jdot_qd + self.k_null * j_qd
            }
        };
        ws.qdd_r.gemv_tr(1.0, j, &a.solve(&now), 1.0);
        ws.a_prev = Some(a);
        ws.j_prev.copy_from(j);
        // The URDF's joint speed limits: a q̇_r beyond them is scaled down as a whole (keeping
        // its direction, so the task-space path is kept and only slowed) and q̈_r with it.
        let scale = belief
            .model
            .joints
            .iter()
            .zip(ws.qd_r.as_slice())
            .map(|(j, v)| {
                if v.abs() > j.velocity {
                    j.velocity / v.abs()
                } else {
                    1.0
                }
            })
            .fold(1.0, f64::min);
        self.velocity_limited = scale < 1.0;
        ws.qd_r *= scale;
        ws.qdd_r *= scale;
        true
    }

    /// Term c of (46), the robot's share of the external wrench, into `c_term`.
    fn external_share(
        &mut self,
        belief: &Belief,
        sensors: &LocalSensors,
        frame: &FrameState,
        chi: &Chi,
        est: &WrenchEstimates,
    ) {
        let dt = belief.dt_s;
        let nn = belief.team_size as f64;
        if self.model_share {
            // (1/N)·(the object's wrench at Σ_h for ẍ̂_v, from its model): no feedback of the
            // measured wrenches; the human's share only with `human_share_filter_s` > 0.
            let o = &belief.object;
            let f = o.mass_kg * (chi[2].fixed_rows::<3>(0) - belief.gravity);
            let r_hc = frame.pose.rotation * o.com_in_h;
            self.c_term = stack(&f, &r_hc.cross(&f)) / nn;
            if self.human_filter_s > 0.0 {
                // The paper's −(1/N)^iĥ_h, through a low-pass (`gains.human_share_filter_s`).
                let a = (dt / self.human_filter_s).min(1.0);
                self.human_share += a * (est.human - self.human_share);
                self.c_term -= self.human_share / nn;
            }
        } else {
            let c_raw = (sensors.grasp_wrench + est.theta - est.human) / nn;
            let a = (dt / self.c_filter_s.max(dt)).min(1.0);
            self.c_term += a * (c_raw - self.c_term);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The 8-DOF stack path of the projection is the general one: same N_dynᵀ τ₀ to rounding,
    /// and both refuse a matrix that is not positive definite.
    #[test]
    fn the_fixed_size_projection_is_the_general_one() {
        let b = DMatrix::from_fn(8, 8, |i, k| ((i * 5 + k * 3) % 7) as f64 * 0.3 - 0.8);
        let m = &b * b.transpose() + DMatrix::identity(8, 8) * 0.5;
        let j = DMatrix::from_fn(6, 8, |i, k| {
            ((i * 31 + k * 17 + i * k * 7) % 23) as f64 / 23.0 - 0.5
        });
        let tau0 = DVector::from_fn(8, |i, _| (i as f64 * 0.9).sin() * 20.0);
        let mut p = Projection::new(8);
        let (mut fixed, mut any) = (DVector::zeros(8), DVector::zeros(8));
        assert!(Projection::null_torque_8(&m, &j, &tau0, &mut fixed));
        p.m.copy_from(&m);
        assert!(p.null_torque_any(&j, &tau0, &mut any));
        let e = (&fixed - &any).amax() / tau0.amax();
        // The task-space acceleration it causes, J M⁻¹ N_dynᵀ τ₀, is zero.
        let task = &j * m.clone().cholesky().unwrap().solve(&fixed);
        println!(
            "fixed vs general {e:.1e} (limit 1e-12), ‖J M⁻¹ τ‖ {:.1e}",
            task.amax()
        );
        assert!(e < 1e-12 && task.amax() < 1e-9);
        let mut not_pd = m.clone();
        not_pd[(2, 2)] = -1.0;
        assert!(!Projection::null_torque_8(&not_pd, &j, &tau0, &mut fixed));
        p.m.copy_from(&not_pd);
        assert!(!p.null_torque_any(&j, &tau0, &mut any));
    }
}
