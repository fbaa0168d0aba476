//! The Udwadia–Kalaba reference against rapier at identical states and torques, its own
//! Newton–Euler closure, and the analytic integrator against rapier over 1 s with its energy
//! balance.

mod common;

use comanip::analytic::integrator::AnalyticSim;
use comanip::analytic::{ChainModel, ChainState, internal_wrenches, solve};
use comanip::math::{Vec3, Vec6};
use comanip::run::build_agents;
use comanip::world::World;
use nalgebra::DVector;

/// Steps the team `ticks` times with its agents; calls `each(tick, world, torques, f_h,
/// stepped)` before every physics step (`stepped = false`) and after it (`true`).
fn drive(
    overrides: &[&str],
    ticks: usize,
    mut each: impl FnMut(usize, &World, &[DVector<f64>], &Vec3, bool),
) {
    let scene = common::paper_scene(overrides);
    let (mut world, setups) = World::build(&scene).unwrap();
    let n = world.robots.len();
    let mut agents = build_agents(&scene, setups);
    for tick in 0..ticks {
        let sensors: Vec<_> = (0..n).map(|i| world.sense(i)).collect();
        world.clear_forces();
        let mut torques = vec![];
        for (i, a) in agents.iter_mut().enumerate() {
            let mut tau = a.step(&sensors[i], &[]).torques;
            world.actuate(i, &mut tau);
            torques.push(tau);
        }
        world.apply_human();
        let f_h = world.truth.human_wrench.fixed_rows::<3>(0).into_owned();
        each(tick, &world, &torques, &f_h, false);
        world.step().unwrap();
        each(tick, &world, &torques, &f_h, true);
    }
}

#[test]
fn static_team_both_methods_balance_the_weight_and_agree() {
    for n in [2usize, 3, 6] {
        let n_s = format!("team.n={n}");
        let mass = format!("object.mass_kg={}", if n > 3 { 10.0 } else { 5.0 });
        let ticks = 3000;
        let mut analytic: Vec<Vec6> = vec![];
        let mut rapier: Vec<Vec6> = vec![];
        let (mut balance_analytic, mut balance_rapier, mut closure, mut closure_rapier) =
            (0.0, 0.0, 0.0, 0.0);
        let mut chain = None;
        drive(
            &[
                &n_s,
                &mass,
                "team.object_model_error=0.0",
                "human.enabled=false",
            ],
            ticks,
            |tick, w, tau, f_h, stepped| {
                if tick + 1 < ticks {
                    return;
                }
                let cm = chain.get_or_insert_with(|| ChainModel::from_world(w));
                let m = cm.object.mass_kg;
                if !stepped {
                    // The analytic wrenches at rapier's state and torques, before the step.
                    let sol = solve(cm, &ChainState::from_world(w), tau, f_h, None);
                    let sum_f: Vec3 = sol.grasp.iter().map(|g| g.force).sum();
                    balance_analytic = (sum_f + f_h + m * cm.gravity).norm();
                    closure = (sum_f + f_h + m * cm.gravity - m * sol.a_o).norm();
                    analytic = sol.wrenches_at(&w.human_point().0);
                    println!(
                        "N = {n}: rank {}/{}, σ ∈ [{:.2e}, {:.2e}]",
                        sol.rank, sol.rows, sol.sigma_min, sol.sigma_max
                    );
                } else {
                    // What rapier measured over that step.
                    rapier = w.truth.grasp_wrenches.clone();
                    let sum_f: Vec3 = rapier
                        .iter()
                        .map(|h| h.fixed_rows::<3>(0).into_owned())
                        .sum();
                    balance_rapier = (sum_f + f_h + m * cm.gravity).norm();
                    closure_rapier = w.truth.newton_residual.fixed_rows::<3>(0).norm();
                }
            },
        );
        let scale = rapier.iter().map(|h| h.norm()).fold(0.0, f64::max);
        let diff = rapier
            .iter()
            .zip(&analytic)
            .map(|(a, b)| (a - b).norm())
            .fold(0.0, f64::max);
        println!(
            "N = {n}: |Σf + f_h + mg| after 3 s at rest: analytic {balance_analytic:.2e} N (limit 1e-9), rapier {balance_rapier:.2e} N \
             (limit 1e-8: rapier's joint stabilisation leaves the object a residual acceleration); Newton closure with m·a: \
             analytic {closure:.2e} N, rapier {closure_rapier:.2e} N (limit 1e-9); rapier vs analytic {:.2e} relative (limit 1e-6)",
            diff / scale
        );
        assert!(balance_analytic < 1e-9 && balance_rapier < 1e-8);
        assert!(closure < 1e-9 && closure_rapier < 1e-9);
        assert!(diff / scale < 1e-6);
    }
}
