//! A second, rapier-free integrator of the closed chain: the Udwadia–Kalaba accelerations with
//! Baumgarte-stabilised grasp constraints, integrated semi-implicitly (velocities first, then
//! positions with the new velocities; the object's rotation by the exponential map).

use nalgebra::DVector;

use super::{Baumgarte, SolveScratch, TeamModel, TeamState, UkSolution, solve_with};
use crate::math::{Quat, Vec3};
use crate::model::dynamics::{kinetic_energy, potential_energy};

/// The integrator's settings and workspace; the state it advances is the caller's.
pub struct AnalyticSim {
    pub dt: f64,
    pub stabilisation: Baumgarte,
    /// The robots' blocks, kept between steps.
    scratch: SolveScratch,
}

impl AnalyticSim {
    /// Default stabilisation: ω = 0.2/dt rad/s (200 rad/s at 1 kHz), critically damped.
    pub fn new(dt: f64) -> Self {
        AnalyticSim {
            dt,
            stabilisation: Baumgarte {
                omega: 0.2 / dt,
                zeta: 1.0,
            },
            scratch: SolveScratch::default(),
        }
    }

    /// One step of `chain` from `s` with joint torques `tau` (per robot) and the human force
    /// `f_h`: `s` after it, and the constrained dynamics at its start.
    pub fn step(
        &mut self,
        chain: &TeamModel,
        s: &mut TeamState,
        tau: &[DVector<f64>],
        f_h: &Vec3,
    ) -> UkSolution {
        let stab = Some(self.stabilisation);
        let sol = solve_with(&mut self.scratch, chain, s, tau, f_h, stab);
        let dt = self.dt;
        for i in 0..s.q.len() {
            // q̇ += q̈ dt, then q += q̇ dt, without temporaries: `axpy` computes
            // (dt·x)·1 + 1·y, the same numbers as y + x·dt.
            s.qd[i].axpy(dt, &sol.qdd[i], 1.0);
            let (q, qd) = (&mut s.q[i], &s.qd[i]);
            q.axpy(dt, qd, 1.0);
        }
        s.v_o += sol.a_o * dt;
        s.w_o += sol.alpha_o * dt;
        s.x_wo.translation.vector += s.v_o * dt;
        s.x_wo.rotation = Quat::from_scaled_axis(s.w_o * dt) * s.x_wo.rotation;
        sol
    }
}

/// Kinetic and potential energy of the whole chain at `s` [J].
pub fn energy(c: &TeamModel, s: &TeamState) -> (f64, f64) {
    let mut ke = 0.0;
    let mut pe = 0.0;
    for i in 0..s.q.len() {
        ke += kinetic_energy(
            c.model(i),
            &c.placements[i],
            s.q[i].as_slice(),
            s.qd[i].as_slice(),
        );
        pe += potential_energy(c.model(i), &c.placements[i], s.q[i].as_slice());
    }
    let rm = s.x_wo.rotation.to_rotation_matrix().into_inner();
    let i_w = rm * c.object.inertia * rm.transpose();
    ke += 0.5 * c.object.mass_kg * s.v_o.norm_squared() + 0.5 * s.w_o.dot(&(i_w * s.w_o));
    pe -= c.object.mass_kg * c.gravity.dot(&s.x_wo.translation.vector);
    (ke, pe)
}
