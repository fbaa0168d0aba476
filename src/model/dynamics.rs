//! Joint-space dynamics M(q) q̈ + C(q, q̇) q̇ + g(q) = τ of one robot (no friction: viscous
//! friction is a scene setting, added by whoever needs it).
//!
//! * [`rnea`]: recursive Newton–Euler, forces and moments at each body's centre of mass.
//! * [`crba`]: composite-rigid-body mass matrix, Plücker world coordinates.
//! * [`coriolis_matrix`]: the Christoffel-consistent C (Ṁ − 2C skew-symmetric), built
//!   analytically as C = ½(Ṁ + D − Dᵀ) with D = ∂(M q̇)/∂q, so that C_ij = Σ_k Γ_ijk q̇_k.
//!   The derivatives come from the motion of each subtree under its joint's screw: for body b
//!   supported by joint j, ∂S_i/∂q_j = S_j × S_i and ∂I_b/∂q_j = S_j ×* I_b − I_b S_j ×.

use nalgebra::{DMatrix, DVector};

use super::Model;
use super::kinematics::Kinematics;
use crate::math::{
    Iso3, Mat3, Mat6, RigidInertia, Vec3, Vec6, bottom, force_cross, motion_cross, spatial_inertia,
    stack, top,
};

/// World inertia data of body `b`: (COM [m], inertia about the COM in world axes [kg·m²]).
fn world_inertia(model: &Model, k: &Kinematics, b: usize) -> (Vec3, Mat3) {
    let body = &model.bodies[b];
    let x = &k.x_wb[b];
    let r = x.rotation.to_rotation_matrix().into_inner();
    let com = x.translation.vector + x.rotation * body.com;
    (com, r * body.inertia * r.transpose())
}

/// Inverse dynamics τ = M q̈ + C q̇ + g by recursive Newton–Euler [N·m or N], n.
pub fn rnea(model: &Model, x_wr: &Iso3, q: &[f64], qd: &[f64], qdd: &[f64]) -> DVector<f64> {
    let k = Kinematics::new(model, x_wr, q, qd, qdd);
    rnea_from(model, &k)
}

/// Same as [`rnea`] on an existing kinematic pass.
pub fn rnea_from(model: &Model, k: &Kinematics) -> DVector<f64> {
    let mut tau = DVector::zeros(model.ndof());
    rnea_into(model, k, &mut vec![], &mut vec![], &mut tau);
    tau
}

/// [`rnea_from`] into `tau` (n), with `force` and `moment` as room for each body's joint
/// force and moment: allocation-free once they have held n (the analytic engine's, each tick).
pub fn rnea_into(
    model: &Model,
    k: &Kinematics,
    force: &mut Vec<Vec3>,
    moment: &mut Vec<Vec3>,
    tau: &mut DVector<f64>,
) {
    let n = model.ndof();
    // Force and moment (about the body origin) each body's joint transmits, world frame.
    force.clear();
    force.resize(n, Vec3::zeros());
    moment.clear();
    moment.resize(n, Vec3::zeros());
    for b in 0..n {
        let (c, i_w) = world_inertia(model, k, b);
        let w = top(&k.v[b]);
        let wd = top(&k.a[b]);
        let a_c = top(&k.point_acceleration(Some(b), &c));
        let m = model.bodies[b].mass;
        let f = m * (a_c - model.gravity);
        let n_c = i_w * wd + w.cross(&(i_w * w));
        force[b] = f;
        moment[b] = n_c + (c - k.x_wb[b].translation.vector).cross(&f);
    }
    assert_eq!(
        tau.len(),
        n,
        "rnea_into: tau must have the model's n entries"
    );
    // Children come after parents (depth-first order): sweep backwards.
    for b in (0..n).rev() {
        let s = &k.s[b];
        // Plücker wrench about the world origin: [n_O; f] with n_O = n_b + o_b × f.
        let o = k.x_wb[b].translation.vector;
        let wrench = stack(&(moment[b] + o.cross(&force[b])), &force[b]);
        tau[b] = s.dot(&wrench);
        if let Some(p) = model.joints[b].parent {
            let op = k.x_wb[p].translation.vector;
            let (fb, mb) = (force[b], moment[b]);
            force[p] += fb;
            moment[p] += mb + (o - op).cross(&fb);
        }
    }
}

/// Generalized gravity g(q) [N·m or N], n.
pub fn gravity(model: &Model, x_wr: &Iso3, q: &[f64]) -> DVector<f64> {
    let z = vec![0.0; model.ndof()];
    rnea(model, x_wr, q, &z, &z)
}

/// Bodies' Plücker spatial inertias about the world origin, n.
fn spatial_inertias(model: &Model, k: &Kinematics) -> Vec<Mat6> {
    (0..model.ndof())
        .map(|b| {
            let (c, i_w) = world_inertia(model, k, b);
            spatial_inertia(model.bodies[b].mass, &c, &i_w)
        })
        .collect()
}

/// Sums a per-body 6×6 (or 6-vector) quantity over each body's subtree.
fn composite<T: Clone + std::ops::AddAssign>(model: &Model, mut per_body: Vec<T>) -> Vec<T> {
    for b in (0..model.ndof()).rev() {
        if let Some(p) = model.joints[b].parent {
            let child = per_body[b].clone();
            per_body[p] += child;
        }
    }
    per_body
}

/// Joint-space mass matrix M(q) by the composite-rigid-body algorithm [kg, kg·m, kg·m²], n × n.
pub fn crba(model: &Model, x_wr: &Iso3, q: &[f64]) -> DMatrix<f64> {
    let k = Kinematics::at_rest(model, x_wr, q);
    crba_from(model, &k)
}

/// Same as [`crba`] on an existing kinematic pass.
pub fn crba_from(model: &Model, k: &Kinematics) -> DMatrix<f64> {
    let n = model.ndof();
    let mut m = DMatrix::zeros(n, n);
    crba_into(model, k, &mut Vec::with_capacity(n), &mut m);
    m
}

/// [`crba_from`] into `m` (n × n), with `ic` as room for the composite inertias (about the
/// world origin, as (m, h, I_O)): allocation-free once `ic` has held n (the control loop's).
pub fn crba_into(model: &Model, k: &Kinematics, ic: &mut Vec<RigidInertia>, m: &mut DMatrix<f64>) {
    let n = model.ndof();
    ic.clear();
    ic.extend((0..n).map(|b| {
        let (c, i_w) = world_inertia(model, k, b);
        RigidInertia::from_com(model.bodies[b].mass, &c, &i_w)
    }));
    for b in (0..n).rev() {
        if let Some(p) = model.joints[b].parent {
            let child = ic[b];
            ic[p] += child;
        }
    }
    m.as_mut_slice().fill(0.0); // the slice: nalgebra's `fill` steps a strided iterator
    for i in 0..n {
        let f = ic[i].times(&k.s[i]);
        m[(i, i)] = k.s[i].dot(&f);
        let mut j = model.joints[i].parent;
        while let Some(jj) = j {
            let v = k.s[jj].dot(&f);
            m[(i, jj)] = v;
            m[(jj, i)] = v;
            j = model.joints[jj].parent;
        }
    }
}

/// The pair (Ṁ, C) at (q, q̇): the time derivative of the mass matrix and the
/// Christoffel-consistent Coriolis matrix, both n × n.
pub fn mass_matrix_dot_and_coriolis(
    model: &Model,
    x_wr: &Iso3,
    q: &[f64],
    qd: &[f64],
) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = model.ndof();
    let z = vec![0.0; n];
    let k = Kinematics::new(model, x_wr, q, qd, &z);
    let inertias = spatial_inertias(model, &k);
    let ic = composite(model, inertias.clone());
    // İ_b = V_b ×* I_b − I_b V_b × summed over subtrees; h_b = I_b V_b likewise.
    let bc = composite(
        model,
        (0..n)
            .map(|b| force_cross(&k.v[b]) * inertias[b] - inertias[b] * motion_cross(&k.v[b]))
            .collect(),
    );
    let hc = composite(
        model,
        (0..n).map(|b| inertias[b] * k.v[b]).collect::<Vec<Vec6>>(),
    );
    let sdot: Vec<Vec6> = (0..n).map(|i| motion_cross(&k.v[i]) * k.s[i]).collect();
    // S_j × V_λ(j): how the velocity of j's subtree changes with q_j.
    let sxv: Vec<Vec6> = (0..n)
        .map(|j| {
            let vp = model.joints[j].parent.map_or(Vec6::zeros(), |p| k.v[p]);
            motion_cross(&k.s[j]) * vp
        })
        .collect();

    let mut mdot = DMatrix::zeros(n, n);
    let mut d = DMatrix::zeros(n, n);
    for i in 0..n {
        for j in 0..n {
            if model.supports(j, i) {
                // j is i or an ancestor: M_ij = S_iᵀ Ic_i S_j.
                let v = sdot[i].dot(&(ic[i] * k.s[j]))
                    + k.s[i].dot(&(bc[i] * k.s[j]))
                    + k.s[i].dot(&(ic[i] * sdot[j]));
                mdot[(i, j)] = v;
                mdot[(j, i)] = v;
                d[(i, j)] = -k.s[i].dot(&(ic[i] * sxv[j]));
            } else if model.supports(i, j) {
                d[(i, j)] = k.s[i].dot(&(force_cross(&k.s[j]) * hc[j] - ic[j] * sxv[j]));
            }
        }
    }
    let c = 0.5 * (&mdot + &d - d.transpose());
    (mdot, c)
}

/// Christoffel-consistent Coriolis matrix C(q, q̇), n × n.
pub fn coriolis_matrix(model: &Model, x_wr: &Iso3, q: &[f64], qd: &[f64]) -> DMatrix<f64> {
    mass_matrix_dot_and_coriolis(model, x_wr, q, qd).1
}

/// Sum of the kinetic energies of the bodies at (q, q̇) [J] (an independent check of M).
pub fn kinetic_energy(model: &Model, x_wr: &Iso3, q: &[f64], qd: &[f64]) -> f64 {
    let z = vec![0.0; model.ndof()];
    let k = Kinematics::new(model, x_wr, q, qd, &z);
    (0..model.ndof())
        .map(|b| {
            let (c, i_w) = world_inertia(model, &k, b);
            let w = top(&k.v[b]);
            let v_c = bottom(&k.v[b]) + w.cross(&c);
            0.5 * model.bodies[b].mass * v_c.norm_squared() + 0.5 * w.dot(&(i_w * w))
        })
        .sum()
}

/// Potential energy of the bodies in gravity [J].
pub fn potential_energy(model: &Model, x_wr: &Iso3, q: &[f64]) -> f64 {
    let k = Kinematics::at_rest(model, x_wr, q);
    (0..model.ndof())
        .map(|b| -model.bodies[b].mass * model.gravity.dot(&world_inertia(model, &k, b).0))
        .sum()
}
