// PATCH (comanip, the exact solve of a star of joint rows; patches/README.md): this whole
// file is new.
//
// Many multibodies welded to one light rigid body (a team of robots holding an object) give
// joint rows coupled through that body's small inverse mass. Projected Gauss–Seidel sweeps
// them one scalar row at a time and converges slowly there (docs of comanip: limits.md,
// "Many robots on a light object"); what a step leaves unconverged feeds the next one.
//
// When every equality row between a multibody link and a rigid body touches the same rigid
// body (the hub), the rows' system has the structure
//
//     (D + U V) Δλ = r,
//
// with D block-diagonal (one block per multibody: its rows' J M⁻¹ Jᵀ plus the rows'
// compliance), U (n × 6) the rows' hub Jacobians and V (6 × n) the hub's inverse mass applied
// to them. Woodbury's identity solves it exactly with one factorisation per block and one of
// the 6 × 6 capacitance matrix I + V D⁻¹ U:
//
//     Δλ = D⁻¹ r − D⁻¹ U (I + V D⁻¹ U)⁻¹ V D⁻¹ r.
//
// The factorisations are made once per substep (the rows' Jacobians are rebuilt there); each
// solver pass then computes the rows' residuals, solves, and applies the impulses. Any other
// generic row (joint limits, motors, loop closures, bounded rows) is still swept by PGS.

use crate::alloc_prelude::*;
use crate::dynamics::solver::GenericJointConstraint;
use crate::dynamics::solver::solver_body::SolverBodies;
use crate::math::{DVector, Real, SPATIAL_DIM};
use na::{Matrix6, Vector6};

/// One row of the star: which constraint, and which side is the multibody link.
#[derive(Copy, Clone, Debug)]
struct StarRow {
    /// Index in the generic joint constraints.
    constraint: usize,
    /// `true` if the link is the constraint's body 1 (the hub is then body 2).
    link_is_body1: bool,
}

/// The rows of one multibody, contiguous in `rows`.
#[derive(Copy, Clone, Debug)]
struct StarBlock {
    /// The multibody's offset in the generic solver velocities.
    solver_vel: u32,
    /// First row in `rows`.
    start: usize,
    /// Number of rows.
    len: usize,
    /// Offset of the block's Cholesky factor (`len × len`, row-major) in `factors`.
    factor: usize,
}

/// The exact solve of the joint rows that form a star around one rigid body.
#[derive(Default, Clone, Debug)]
pub struct StarJointSolve {
    active: bool,
    /// The hub's index in the solver bodies.
    hub: u32,
    rows: Vec<StarRow>,
    blocks: Vec<StarBlock>,
    /// Per generic constraint: whether it is solved here rather than swept.
    in_star: Vec<bool>,
    /// The blocks' Cholesky factors.
    factors: Vec<Real>,
    /// D⁻¹ U, one 6-vector per row.
    d_inv_u: Vec<Vector6<Real>>,
    /// The capacitance matrix I + V D⁻¹ U, LU-factored.
    capacitance: Option<na::LU<Real, na::U6, na::U6>>,
    /// Scratch: the residuals, then D⁻¹ r, then Δλ.
    scratch: Vec<Real>,
}

impl StarJointSolve {
    /// Whether the last `prepare` found a star and factored it.
    pub fn is_active(&self) -> bool {
        self.active
    }

    /// Whether generic constraint `i` is solved by the star (not swept).
    #[inline]
    pub fn solves(&self, i: usize) -> bool {
        self.active && self.in_star[i]
    }

    /// Whether every generic joint row is in the star.
    pub fn covers_all(&self) -> bool {
        self.active && self.rows.len() == self.in_star.len()
    }

    /// Turns the solve off (the constraints are swept as by rapier).
    pub fn deactivate(&mut self) {
        self.active = false;
    }

    /// Finds the star among `constraints` and factors its system. Leaves the solve inactive
    /// (every row swept) if there is no star of at least two multibodies, if the equality rows
    /// touch more than one rigid body, if one multibody's rows are not contiguous, or if a
    /// factorisation fails.
    pub fn prepare(&mut self, constraints: &[GenericJointConstraint], jacobians: &DVector) {
        self.active = false;
        self.rows.clear();
        self.blocks.clear();
        self.in_star.clear();
        self.in_star.resize(constraints.len(), false);
        let mut hub = None;
        for (i, c) in constraints.iter().enumerate() {
            let one_link_one_body = c.is_rigid_body1 != c.is_rigid_body2
                && c.solver_vel1 != u32::MAX
                && c.solver_vel2 != u32::MAX;
            if !one_link_one_body || c.impulse_bounds != [-Real::MAX, Real::MAX] {
                continue;
            }
            let link_is_body1 = c.is_rigid_body2;
            let (body, link) = if link_is_body1 {
                (c.solver_vel2, c.solver_vel1)
            } else {
                (c.solver_vel1, c.solver_vel2)
            };
            match hub {
                None => hub = Some(body),
                Some(h) if h != body => return,
                Some(_) => {}
            }
            match self.blocks.last_mut() {
                Some(b) if b.solver_vel == link && b.start + b.len == self.rows.len() => b.len += 1,
                _ => {
                    if self.blocks.iter().any(|b| b.solver_vel == link) {
                        return; // one multibody's rows apart: their coupling would be lost
                    }
                    self.blocks.push(StarBlock {
                        solver_vel: link,
                        start: self.rows.len(),
                        len: 1,
                        factor: 0,
                    });
                }
            }
            self.rows.push(StarRow {
                constraint: i,
                link_is_body1,
            });
            self.in_star[i] = true;
        }
        let Some(hub) = hub else { return };
        if self.blocks.len() < 2 {
            return;
        }
        self.hub = hub;
        let jac = jacobians.as_slice();

        // Each block: D_b = U_b W_b U_bᵀ + C_b (the link's part and the rows' compliance),
        // Cholesky-factored in place.
        let mut size = 0;
        for b in self.blocks.iter_mut() {
            b.factor = size;
            size += b.len * b.len;
        }
        self.factors.clear();
        self.factors.resize(size, 0.0);
        for b in &self.blocks {
            let f = &mut self.factors[b.factor..b.factor + b.len * b.len];
            for a in 0..b.len {
                let (ca, ra) = (
                    &constraints[self.rows[b.start + a].constraint],
                    self.rows[b.start + a],
                );
                let (ja, _) = link_side(ca, ra.link_is_body1, jac);
                for c in 0..=a {
                    let rc = self.rows[b.start + c];
                    let cc = &constraints[rc.constraint];
                    let (_, wjc) = link_side(cc, rc.link_is_body1, jac);
                    // Both rows measure and push the link with the same sign convention up to
                    // their own side's sign; the product of the two signs is the coupling's.
                    let sign = side_sign(ra.link_is_body1) * side_sign(rc.link_is_body1);
                    let mut v = sign * dot(ja, wjc);
                    if a == c {
                        v += ca.cfm_gain;
                    }
                    f[a * b.len + c] = v;
                }
            }
            if !cholesky_in_place(f, b.len) {
                return;
            }
        }

        // D⁻¹ U, then the capacitance I + V D⁻¹ U.
        self.d_inv_u.clear();
        self.d_inv_u.resize(self.rows.len(), Vector6::zeros());
        self.scratch.resize(self.rows.len(), 0.0);
        for col in 0..SPATIAL_DIM {
            for (k, row) in self.rows.iter().enumerate() {
                let c = &constraints[row.constraint];
                let (j_hub, _) = hub_side(c, row.link_is_body1, jac);
                self.scratch[k] = side_sign(!row.link_is_body1) * j_hub[col];
            }
            for b in &self.blocks {
                let f = &self.factors[b.factor..b.factor + b.len * b.len];
                cholesky_solve(f, b.len, &mut self.scratch[b.start..b.start + b.len]);
            }
            for k in 0..self.rows.len() {
                self.d_inv_u[k][col] = self.scratch[k];
            }
        }
        let mut capacitance = Matrix6::<Real>::identity();
        for (k, row) in self.rows.iter().enumerate() {
            let c = &constraints[row.constraint];
            let (_, wj_hub) = hub_side(c, row.link_is_body1, jac);
            let v = Vector6::from_column_slice(wj_hub) * side_sign(!row.link_is_body1);
            capacitance += v * self.d_inv_u[k].transpose();
        }
        let lu = capacitance.lu();
        if !lu.is_invertible() {
            return;
        }
        self.capacitance = Some(lu);
        self.active = true;
    }

    /// Solves the star's rows exactly at the current velocities and applies the impulses.
    /// `wo_bias`: the pass without the position bias (its rows' rhs are switched first).
    pub fn solve(
        &mut self,
        constraints: &mut [GenericJointConstraint],
        jacobians: &DVector,
        solver_bodies: &mut SolverBodies,
        generic_solver_vels: &mut DVector,
        wo_bias: bool,
    ) {
        let jac = jacobians.as_slice();
        let hub = self.hub as usize;
        let generic = generic_solver_vels.as_mut_slice();

        // The residual of each row: what its PGS update would see.
        for (k, row) in self.rows.iter().enumerate() {
            let c = &mut constraints[row.constraint];
            if wo_bias {
                c.remove_bias_from_rhs();
            }
            let (j1, j2) = (
                &jac[c.j_id1..c.j_id1 + c.ndofs1],
                &jac[c.j_id2..c.j_id2 + c.ndofs2],
            );
            let hub_vel = solver_bodies.vels[hub].as_slice();
            let (vel1, vel2) = if row.link_is_body1 {
                let s = c.solver_vel1 as usize;
                (dot(j1, &generic[s..s + c.ndofs1]), dot(j2, hub_vel))
            } else {
                let s = c.solver_vel2 as usize;
                (dot(j1, hub_vel), dot(j2, &generic[s..s + c.ndofs2]))
            };
            self.scratch[k] = c.rhs + (vel2 - vel1) - c.cfm_gain * c.impulse;
        }

        // Woodbury: z = D⁻¹ r, Δλ = z − D⁻¹U (I + V D⁻¹U)⁻¹ V z.
        for b in &self.blocks {
            let f = &self.factors[b.factor..b.factor + b.len * b.len];
            cholesky_solve(f, b.len, &mut self.scratch[b.start..b.start + b.len]);
        }
        let mut vz = Vector6::<Real>::zeros();
        for (k, row) in self.rows.iter().enumerate() {
            let c = &constraints[row.constraint];
            let (_, wj_hub) = hub_side(c, row.link_is_body1, jac);
            let s = side_sign(!row.link_is_body1) * self.scratch[k];
            for a in 0..SPATIAL_DIM {
                vz[a] += s * wj_hub[a];
            }
        }
        let Some(t) = self.capacitance.as_ref().and_then(|lu| lu.solve(&vz)) else {
            return;
        };
        for (k, x) in self.scratch.iter_mut().enumerate() {
            *x -= self.d_inv_u[k].dot(&t);
        }

        // Apply: body 1 receives +Δλ M⁻¹Jᵀ, body 2 −Δλ M⁻¹Jᵀ, as in the row's own solve.
        for (k, row) in self.rows.iter().enumerate() {
            let c = &mut constraints[row.constraint];
            let delta = self.scratch[k];
            c.impulse += delta;
            let wj1 = &jac[c.j_id1 + c.ndofs1..c.j_id1 + 2 * c.ndofs1];
            let wj2 = &jac[c.j_id2 + c.ndofs2..c.j_id2 + 2 * c.ndofs2];
            if row.link_is_body1 {
                let s = c.solver_vel1 as usize;
                axpy(&mut generic[s..s + c.ndofs1], delta, wj1);
                axpy(solver_bodies.vels[hub].as_mut_slice(), -delta, wj2);
            } else {
                let s = c.solver_vel2 as usize;
                axpy(solver_bodies.vels[hub].as_mut_slice(), delta, wj1);
                axpy(&mut generic[s..s + c.ndofs2], -delta, wj2);
            }
        }
    }
}

/// The sign with which a row's measurement `rhs + J₂v₂ − J₁v₁` sees its side's velocity;
/// the side's impulse is applied with the opposite sign.
#[inline]
fn side_sign(is_body1: bool) -> Real {
    if is_body1 { -1.0 } else { 1.0 }
}

/// The link side's Jacobian and M⁻¹-weighted Jacobian.
#[inline]
fn link_side<'a>(
    c: &GenericJointConstraint,
    link_is_body1: bool,
    jac: &'a [Real],
) -> (&'a [Real], &'a [Real]) {
    let (id, n) = if link_is_body1 {
        (c.j_id1, c.ndofs1)
    } else {
        (c.j_id2, c.ndofs2)
    };
    jac[id..id + 2 * n].split_at(n)
}

/// The hub side's Jacobian and M⁻¹-weighted Jacobian (6 each).
#[inline]
fn hub_side<'a>(
    c: &GenericJointConstraint,
    link_is_body1: bool,
    jac: &'a [Real],
) -> (&'a [Real], &'a [Real]) {
    let id = if link_is_body1 { c.j_id2 } else { c.j_id1 };
    jac[id..id + 2 * SPATIAL_DIM].split_at(SPATIAL_DIM)
}

#[inline]
fn dot(a: &[Real], b: &[Real]) -> Real {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[inline]
fn axpy(y: &mut [Real], a: Real, x: &[Real]) {
    for (y, x) in y.iter_mut().zip(x) {
        *y += a * x;
    }
}

/// Cholesky factorisation L Lᵀ of the symmetric `n × n` matrix whose lower triangle is in `f`
/// (row-major), in place; `false` if it is not positive definite.
fn cholesky_in_place(f: &mut [Real], n: usize) -> bool {
    for j in 0..n {
        let mut d = f[j * n + j];
        for k in 0..j {
            d -= f[j * n + k] * f[j * n + k];
        }
        if !(d > 0.0) {
            return false;
        }
        let d = d.sqrt();
        f[j * n + j] = d;
        for i in j + 1..n {
            let mut s = f[i * n + j];
            for k in 0..j {
                s -= f[i * n + k] * f[j * n + k];
            }
            f[i * n + j] = s / d;
        }
    }
    true
}

/// Solves L Lᵀ x = b in place, `l` from [`cholesky_in_place`].
fn cholesky_solve(l: &[Real], n: usize, b: &mut [Real]) {
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i * n + k] * b[k];
        }
        b[i] = s / l[i * n + i];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in i + 1..n {
            s -= l[k * n + i] * b[k];
        }
        b[i] = s / l[i * n + i];
    }
}
