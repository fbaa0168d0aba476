//! The Slotine-Li regressor Y(q, q̇, q̇_r, q̈_r) with Y π = M(q) q̈_r + C(q, q̇) q̇_r + g(q) + F q̇_r,
//! for the Christoffel-consistent C of [`super::dynamics`] (so Ṁ − 2C is skew-symmetric, which
//! the adaptive law's Lyapunov argument needs).
//!
//! Parameters: per moving body, 10 inertial parameters about its joint (body) frame, in
//! Pinocchio's order π_b = [m, mc_x, mc_y, mc_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz] (I about
//! the body origin, body axes), then one viscous friction coefficient per joint: 11 n in all.
//!
//! Algorithm: a modified recursive Newton–Euler pass in world Plücker coordinates
//! (Echeandia & Wensing 2021): a_r,b = a_r,λ + S_b q̈_r,b + (V_b × S_b) q̇_r,b from
//! a_r,0 = −[0; g], and the body force f_b = I_b a_r,b + B(V_b, I_b) V_r,b with
//! B(V, I) V_r = ½[V ×* (I V_r) − I (V × V_r) + V_r ×* (I V)], which yields exactly the
//! Christoffel-consistent C q̇_r; τ_j = S_jᵀ Σ_{b ∈ subtree(j)} f_b. Every f_b is linear in I_b,
//! hence in π_b: the regressor's columns come from the same pass with I_b replaced by each
//! parameter's basis inertia.

use nalgebra::{DMatrix, DVector};

use super::Model;
use super::kinematics::Kinematics;
use crate::math::{
    Iso3, Mat3, RigidInertia, Vec3, Vec6, bottom, force_cross_times, motion_cross_times, stack, top,
};

/// Number of regressor columns per body.
pub const PARAMS_PER_BODY: usize = 10;

/// The model's true parameter vector π (11 n): inertial parameters then friction.
pub fn parameters(model: &Model, friction: f64) -> DVector<f64> {
    let n = model.ndof();
    let mut pi = DVector::zeros(11 * n);
    for (b, body) in model.bodies.iter().enumerate() {
        let (m, c) = (body.mass, body.com);
        // Parallel axis: I_O = I_c + m(|c|² I − c cᵀ).
        let i_o = body.inertia + m * (c.norm_squared() * Mat3::identity() - c * c.transpose());
        let p = [
            m,
            m * c.x,
            m * c.y,
            m * c.z,
            i_o[(0, 0)],
            i_o[(0, 1)],
            i_o[(1, 1)],
            i_o[(0, 2)],
            i_o[(1, 2)],
            i_o[(2, 2)],
        ];
        pi.rows_mut(PARAMS_PER_BODY * b, PARAMS_PER_BODY)
            .copy_from_slice(&p);
    }
    pi.rows_mut(PARAMS_PER_BODY * n, n).fill(friction);
    pi
}

/// The spatial inertia (Plücker `[ω; v]` about the body origin, body axes) of parameters
/// π_b = [m, h = m c, I_O].
fn body_inertia(p: &[f64]) -> RigidInertia {
    RigidInertia {
        m: p[0],
        h: Vec3::new(p[1], p[2], p[3]),
        i_o: Mat3::new(p[4], p[5], p[7], p[5], p[6], p[8], p[7], p[8], p[9]),
    }
}

/// A body frame's pose as the Plücker transforms need it: R (world ← body) and the origin p.
#[derive(Clone, Copy)]
struct BodyFrame {
    r: Mat3,
    p: Vec3,
}

impl BodyFrame {
    fn of(x: &Iso3) -> Self {
        BodyFrame {
            r: x.rotation.to_rotation_matrix().into_inner(),
            p: x.translation.vector,
        }
    }

    /// A world motion `[ω; v_O]` in body coordinates: `[Rᵀω; Rᵀ(v_O − p × ω)]`.
    fn motion_to_body(&self, m: &Vec6) -> Vec6 {
        // Written out, in nalgebra's order of operations (the same numbers as
        // `stack(&Rᵀω, &Rᵀ(v − p × ω))`), so that the six components stay in registers.
        let (r, p) = (&self.r, &self.p);
        let (w0, w1, w2) = (m[0], m[1], m[2]);
        let v0 = m[3] - (p.y * w2 - p.z * w1);
        let v1 = m[4] - (p.z * w0 - p.x * w2);
        let v2 = m[5] - (p.x * w1 - p.y * w0);
        let rt =
            |c: usize, x0: f64, x1: f64, x2: f64| r[(0, c)] * x0 + r[(1, c)] * x1 + r[(2, c)] * x2;
        Vec6::new(
            rt(0, w0, w1, w2),
            rt(1, w0, w1, w2),
            rt(2, w0, w1, w2),
            rt(0, v0, v1, v2),
            rt(1, v0, v1, v2),
            rt(2, v0, v1, v2),
        )
    }

    /// A body force `[n; f]` in world coordinates about the origin: `[R n + p × R f; R f]`
    /// (the transpose of the motion transform).
    fn force_to_world(&self, f: &Vec6) -> Vec6 {
        let (n, ff) = (self.r * top(f), self.r * bottom(f));
        stack(&(n + self.p.cross(&ff)), &ff)
    }
}

/// Room for the modified pass: per body V_r,b, a_r,b (world Plücker), the body-frame terms
/// [`BodyTerms`] (for the full regressor), the bodies' forces and W_b of
/// [`regressor_products`]. Reused across ticks, the pass allocates nothing (the control
/// loop's).
pub struct ReferencePass {
    v_r: Vec<Vec6>,
    a_r: Vec<Vec6>,
    body: Vec<BodyTerms>,
    f: Vec<Vec6>,
    big_w: Vec<Vec6>,
}

/// Body b's terms of (the modified RNEA's) f = I a_r + ½[V ×* (I V_r) − I (V × V_r) +
/// V_r ×* (I V)] in body coordinates, where I is constant: the body frame, a = a_r −
/// ½ V × V_r, V and V_r.
struct BodyTerms {
    frame: BodyFrame,
    a: Vec6,
    v: Vec6,
    v_r: Vec6,
}

impl BodyTerms {
    /// Body `b`'s terms on the kinematics `k`, from its V_r and a_r (world Plücker). The
    /// spatial cross products commute with Plücker transforms, so the body-frame evaluation
    /// equals the world one with I_w = Xᵀ I X, at a tenth of the cost per parameter (no 6 × 6
    /// congruence for each of the 10 n basis inertias).
    #[inline(always)] // the control loop's pass: 39.8 M → 37.6 M instructions per 1000 ticks
    fn of(k: &Kinematics, b: usize, v_r: &Vec6, a_r: &Vec6) -> Self {
        let frame = BodyFrame::of(&k.x_wb[b]);
        let (v, vr) = (frame.motion_to_body(&k.v[b]), frame.motion_to_body(v_r));
        BodyTerms {
            frame,
            a: frame.motion_to_body(a_r) - 0.5 * motion_cross_times(&v, &vr),
            v,
            v_r: vr,
        }
    }

    /// f_b = I a + ½[V ×* (I V_r) + V_r ×* (I V)] for the body-frame parameters `params`
    /// (10), in world Plücker coordinates.
    #[inline(always)] // the control loop's pass: 39.8 M → 37.6 M instructions per 1000 ticks
    fn force(&self, params: &[f64]) -> Vec6 {
        let i_b = body_inertia(params);
        let f_b = i_b.times(&self.a)
            + 0.5
                * (force_cross_times(&self.v, &i_b.times(&self.v_r))
                    + force_cross_times(&self.v_r, &i_b.times(&self.v)));
        self.frame.force_to_world(&f_b)
    }
}

/// V_r,b and a_r,b (world Plücker) of body `b` from its parent's `(V_r, a_r)`:
/// V_r,b = V_r,λ + S_b q̇_r,b and a_r,b = a_r,λ + S_b q̈_r,b + Ṡ_b q̇_r,b.
#[inline(always)] // the control loop's pass: 39.8 M → 37.6 M instructions per 1000 ticks
fn reference_motion(
    k: &Kinematics,
    b: usize,
    (vp, ap): (Vec6, Vec6),
    qd_r: &[f64],
    qdd_r: &[f64],
) -> (Vec6, Vec6) {
    (
        vp + k.s[b] * qd_r[b],
        ap + k.s[b] * qdd_r[b] + k.s_dot[b] * qd_r[b],
    )
}

impl ReferencePass {
    /// Room for an n-body pass.
    pub fn new(n: usize) -> Self {
        ReferencePass {
            v_r: Vec::with_capacity(n),
            a_r: Vec::with_capacity(n),
            body: Vec::with_capacity(n),
            f: Vec::with_capacity(n),
            big_w: Vec::with_capacity(n),
        }
    }

    /// The pass at (q̇_r, q̈_r) on the kinematics `k` at (q, q̇) (its q̈ is not used), with
    /// every body's terms kept (the full regressor evaluates each for ten basis inertias).
    fn run(&mut self, model: &Model, k: &Kinematics, qd_r: &[f64], qdd_r: &[f64]) {
        let a0 = stack(&Vec3::zeros(), &(-model.gravity));
        let (v_r, a_r) = (&mut self.v_r, &mut self.a_r);
        v_r.clear();
        a_r.clear();
        for (i, j) in model.joints.iter().enumerate() {
            let parent = j.parent.map_or((Vec6::zeros(), a0), |p| (v_r[p], a_r[p]));
            let (vr, ar) = reference_motion(k, i, parent, qd_r, qdd_r);
            v_r.push(vr);
            a_r.push(ar);
        }
        self.body.clear();
        self.body
            .extend((0..model.ndof()).map(|b| BodyTerms::of(k, b, &v_r[b], &a_r[b])));
    }
}

/// The kinematic pass at (q, q̇) (q̈ zero, not used by the modified pass), freshly allocated.
fn kinematics_at(model: &Model, x_wr: &Iso3, q: &[f64], qd: &[f64]) -> Kinematics {
    let mut k = Kinematics::empty(model.ndof());
    k.update(model, x_wr, q, qd, None);
    k
}

/// The regressor Y (n × 11 n) at (q, q̇, q̇_r, q̈_r).
pub fn regressor(
    model: &Model,
    x_wr: &Iso3,
    q: &[f64],
    qd: &[f64],
    qd_r: &[f64],
    qdd_r: &[f64],
) -> DMatrix<f64> {
    let n = model.ndof();
    let k = kinematics_at(model, x_wr, q, qd);
    let mut pass = ReferencePass::new(n);
    pass.run(model, &k, qd_r, qdd_r);
    let mut y = DMatrix::zeros(n, 11 * n);
    let mut basis = [0.0; PARAMS_PER_BODY];
    for b in 0..n {
        for p in 0..PARAMS_PER_BODY {
            basis.fill(0.0);
            basis[p] = 1.0;
            // Off-diagonal inertia entries appear twice in I_O: the basis has both.
            let f = pass.body[b].force(&basis);
            let col = PARAMS_PER_BODY * b + p;
            // τ_j = S_jᵀ f for every joint j supporting b.
            let mut j = Some(b);
            while let Some(jj) = j {
                y[(jj, col)] = k.s[jj].dot(&f);
                j = model.joints[jj].parent;
            }
        }
    }
    for i in 0..n {
        y[(i, PARAMS_PER_BODY * n + i)] = qd_r[i];
    }
    y
}

/// M q̈_r + C(q, q̇) q̇_r + g by the same modified pass with the model's own inertias (no
/// friction): an O(n) evaluation of what Y π gives.
pub fn slotine_li_torques(
    model: &Model,
    x_wr: &Iso3,
    q: &[f64],
    qd: &[f64],
    qd_r: &[f64],
    qdd_r: &[f64],
) -> DVector<f64> {
    let (pi, w) = (parameters(model, 0.0), DVector::zeros(model.ndof()));
    regressor_products(model, x_wr, q, qd, qd_r, qdd_r, &pi, &w).0
}

/// d/dπ_b of xᵀ I(π_b) y for the body spatial inertia of [`body_inertia`] (Plücker [ω; v]):
/// xᵀIy = x_ωᵀ I_O y_ω + x_ωᵀ (h × y_v) − x_vᵀ (h × y_ω) + m x_v·y_v, h = m c.
fn bilinear_coefficients(x: &Vec6, y: &Vec6) -> [f64; PARAMS_PER_BODY] {
    let (xw, xv) = (x.fixed_rows::<3>(0), x.fixed_rows::<3>(3));
    let (yw, yv) = (y.fixed_rows::<3>(0), y.fixed_rows::<3>(3));
    let h = yv.cross(&xw) - yw.cross(&xv);
    [
        xv.dot(&yv),
        h.x,
        h.y,
        h.z,
        xw.x * yw.x,
        xw.x * yw.y + xw.y * yw.x,
        xw.y * yw.y,
        xw.x * yw.z + xw.z * yw.x,
        xw.y * yw.z + xw.z * yw.y,
        xw.z * yw.z,
    ]
}

/// Y π̂ and Yᵀ w at (q, q̇, q̇_r, q̈_r) without forming Y (n × 11 n): what the adaptive law needs
/// each tick (its torques and the update (47)), O(n) bodies instead of 10 n force evaluations.
/// Column (b, p) of Y is τ_j = S_jᵀ f_b(e_p) for the joints j supporting b, so
/// (Yᵀw)_(b,p) = f_b(e_p)·W_b with W_b = Σ_{j supporting b} w_j S_j, and f_b is linear in π_b.
#[allow(clippy::too_many_arguments)]
pub fn regressor_products(
    model: &Model,
    x_wr: &Iso3,
    q: &[f64],
    qd: &[f64],
    qd_r: &[f64],
    qdd_r: &[f64],
    pi: &DVector<f64>,
    w: &DVector<f64>,
) -> (DVector<f64>, DVector<f64>) {
    let n = model.ndof();
    let (k, mut pass) = (kinematics_at(model, x_wr, q, qd), ReferencePass::new(n));
    let (mut y_pi, mut yt_w) = (DVector::zeros(n), DVector::zeros(PARAMS_PER_BODY * n + n));
    regressor_products_into(
        model, &k, qd_r, qdd_r, pi, w, &mut pass, &mut y_pi, &mut yt_w,
    );
    (y_pi, yt_w)
}

/// [`regressor_products`] on the kinematics `k` at (q, q̇) (its q̈ is not used), into `y_pi`
/// (n) and `yt_w` (11 n), with `pass` as room: allocation-free (the adaptive law's, each
/// tick).
#[allow(clippy::too_many_arguments)]
pub fn regressor_products_into(
    model: &Model,
    k: &Kinematics,
    qd_r: &[f64],
    qdd_r: &[f64],
    pi: &DVector<f64>,
    w: &DVector<f64>,
    pass: &mut ReferencePass,
    y_pi: &mut DVector<f64>,
    yt_w: &mut DVector<f64>,
) {
    let n = model.ndof();
    // One pass outwards does every body: its reference motion and W_b (world), its terms in
    // body coordinates, its force for π̂_b and its ten coefficients of Yᵀw; then the forces go
    // inwards to the joints. The same steps as [`ReferencePass::run`], without keeping the
    // body terms.
    let a0 = stack(&Vec3::zeros(), &(-model.gravity));
    let (v_r, a_r, big_w, f) = (&mut pass.v_r, &mut pass.a_r, &mut pass.big_w, &mut pass.f);
    v_r.clear();
    a_r.clear();
    big_w.clear();
    f.clear();
    for (b, joint) in model.joints.iter().enumerate() {
        let (vp, ap, wp) = joint
            .parent
            .map_or((Vec6::zeros(), a0, Vec6::zeros()), |p| {
                (v_r[p], a_r[p], big_w[p])
            });
        let (vr, ar) = reference_motion(k, b, (vp, ap), qd_r, qdd_r);
        v_r.push(vr);
        a_r.push(ar);
        big_w.push(wp + k.s[b] * w[b]);
        let t = BodyTerms::of(k, b, &v_r[b], &a_r[b]);
        // Y π̂: body b's force for π̂_b.
        f.push(t.force(&pi.as_slice()[PARAMS_PER_BODY * b..PARAMS_PER_BODY * (b + 1)]));
        // Yᵀ w: f_b(e_p) = Xᵀ[I_p a + ½(V ×* I_p V_r + V_r ×* I_p V)], so with ω = X W_b,
        // f_b(e_p)·W_b = ωᵀI_p a + ½ (V ×*ᵀω)ᵀ I_p V_r + ½ (V_r ×*ᵀω)ᵀ I_p V.
        let (a, v, vr) = (&t.a, &t.v, &t.v_r);
        let omega = t.frame.motion_to_body(&big_w[b]);
        // (V ×*)ᵀ ω = −V × ω, since V ×* = −(V ×)ᵀ.
        let c1 = bilinear_coefficients(&omega, a);
        let c2 = bilinear_coefficients(&-motion_cross_times(v, &omega), vr);
        let c3 = bilinear_coefficients(&-motion_cross_times(vr, &omega), v);
        for p in 0..PARAMS_PER_BODY {
            yt_w[PARAMS_PER_BODY * b + p] = c1[p] + 0.5 * (c2[p] + c3[p]);
        }
        yt_w[PARAMS_PER_BODY * n + b] = qd_r[b] * w[b];
    }
    // Y π̂: the forces summed towards the root, projected on the joint axes, plus friction.
    for b in (0..n).rev() {
        y_pi[b] = k.s[b].dot(&f[b]) + pi[PARAMS_PER_BODY * n + b] * qd_r[b];
        if let Some(p) = model.joints[b].parent {
            let fb = f[b];
            f[p] += fb;
        }
    }
}
