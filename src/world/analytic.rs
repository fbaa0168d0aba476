//! The analytic closed chain as the world's engine: it advances the world's state itself.

use nalgebra::DVector;

use super::Engine;
use crate::analytic::grasp_separations_into;
use crate::analytic::integrator::AnalyticSim;
use crate::math::Vec3;
use crate::team::{JointWrench, TeamModel, TeamState};

impl Engine for AnalyticSim {
    fn step(
        &mut self,
        team: &TeamModel,
        chain: &mut TeamState,
        torques: &[DVector<f64>],
        f_h: &Vec3,
        // Its object block applies f_h at Σ_h of `chain`, the same point.
        _p_h: &Vec3,
        wrenches: &mut Vec<JointWrench>,
    ) {
        let solution = AnalyticSim::step(self, team, chain, torques, f_h);
        wrenches.clone_from(&solution.grasp);
    }

    fn separations(&self, team: &TeamModel, chain: &TeamState, out: &mut Vec<(f64, f64)>) {
        grasp_separations_into(team, chain, out);
    }
}
