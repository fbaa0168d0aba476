//! A second, rapier-free integrator of the closed chain: the Udwadia–Kalaba accelerations with
//! Baumgarte-stabilised grasp constraints, integrated semi-implicitly (velocities first, then
//! positions with the new velocities; the object's rotation by the exponential map).

use nalgebra::DVector;

use super::{Baumgarte, SolveScratch, TeamModel, TeamState, UkSolution, solve_with};
use crate::math::{Quat, Vec3};
use crate::model::dynamics::{kinetic_energy, potential_energy};

pub struct AnalyticSim {
    pub chain: TeamModel,
    pub state: TeamState,
    pub dt: f64,
    pub stabilisation: Baumgarte,
    /// The robots' blocks, kept between steps.
    scratch: SolveScratch,
}

impl AnalyticSim {
    /// Default stabilisation: ω = 0.2/dt rad/s (200 rad/s at 1 kHz), critically damped.
    pub fn new(chain: TeamModel, state: TeamState, dt: f64) -> Self {
        AnalyticSim {
            chain,
            state,
            dt,
            stabilisation: Baumgarte {
                omega: 0.2 / dt,
                zeta: 1.0,
            },
            scratch: SolveScratch::default(),
        }
    }

    /// One step with joint torques `tau` (per robot) and the human force `f_h`.
    pub fn step(&mut self, tau: &[DVector<f64>], f_h: &Vec3) -> UkSolution {
        let stab = Some(self.stabilisation);
        let sol = solve_with(&mut self.scratch, &self.chain, &self.state, tau, f_h, stab);
        let dt = self.dt;
        let s = &mut self.state;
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

    /// Kinetic and potential energy of the whole chain [J].
    pub fn energy(&self) -> (f64, f64) {
        let c = &self.chain;
        let s = &self.state;
        let mut ke = 0.0;
        let mut pe = 0.0;
        for i in 0..s.q.len() {
            ke += kinetic_energy(
                &c.model,
                &c.placements[i],
                s.q[i].as_slice(),
                s.qd[i].as_slice(),
            );
            pe += potential_energy(&c.model, &c.placements[i], s.q[i].as_slice());
        }
        let rm = s.x_wo.rotation.to_rotation_matrix().into_inner();
        let i_w = rm * c.object.inertia * rm.transpose();
        ke += 0.5 * c.object.mass_kg * s.v_o.norm_squared() + 0.5 * s.w_o.dot(&(i_w * s.w_o));
        pe -= c.object.mass_kg * c.gravity.dot(&s.x_wo.translation.vector);
        (ke, pe)
    }

    /// Human grasp point velocity (for the human's power).
    pub fn human_point(&self) -> (Vec3, Vec3) {
        let s = &self.state;
        let p = s.x_wo * nalgebra::Point3::from(self.chain.object.human_point);
        (
            p.coords,
            s.v_o + s.w_o.cross(&(p.coords - s.x_wo.translation.vector)),
        )
    }
}
