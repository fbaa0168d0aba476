//! The Udwadia–Kalaba reference against rapier at identical states and torques, its own
//! Newton–Euler closure, and the analytic integrator against rapier over 1 s with its energy
//! balance.

mod common;

use comanip::analytic::integrator::{AnalyticSim, energy};
use comanip::analytic::{grasp_separations_into, solve};
use comanip::math::{Vec3, Vec6};
use comanip::team::{TeamModel, TeamState};

#[test]
fn static_team_both_methods_balance_the_weight_and_agree() {
    // Every team on the paper's 5 kg object: from 8 robots rapier solves the grasp rows
    // exactly (`physics.joint_sweeps = "auto"`, issue 28).
    for n in [2usize, 3, 6, 12] {
        let n_s = format!("team.n={n}");
        let ticks = 3000;
        let mut analytic: Vec<Vec6> = vec![];
        let mut rapier: Vec<Vec6> = vec![];
        let (mut balance_analytic, mut balance_rapier, mut closure, mut closure_rapier) =
            (0.0, 0.0, 0.0, 0.0);
        let mut chain = None;
        common::drive(
            &[&n_s, "team.object_model_error=0.0", "human.enabled=false"],
            ticks,
            |tick, w, tau, f_h, stepped| {
                if tick + 1 < ticks {
                    return;
                }
                let cm = chain.get_or_insert_with(|| w.model().team.clone());
                let m = cm.object.mass_kg;
                if !stepped {
                    // The analytic wrenches at rapier's state and torques, before the step.
                    let sol = solve(cm, &w.state().chain, tau, f_h, None);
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
                    rapier = w.state().grasp_wrenches.clone();
                    let sum_f: Vec3 = rapier
                        .iter()
                        .map(|h| h.fixed_rows::<3>(0).into_owned())
                        .sum();
                    balance_rapier = (sum_f + f_h + m * cm.gravity).norm();
                    closure_rapier = w.truth().newton_residual.fixed_rows::<3>(0).norm();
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

/// Overrides for a circular motion of Σ_h of radius `r` and period `t`, starting where the
/// object is (the circle's centre is r to the −x side), ramped in over 1 s.
fn circle(r: f64, t: f64) -> Vec<String> {
    vec![
        "team.low_level=\"track\"".into(),
        "team.leader_layer=\"reference\"".into(),
        "trajectory.kind=\"circle\"".into(),
        format!("trajectory.centre_m=[{},0.0,0.94]", -r),
        format!("trajectory.radius_m={r}"),
        format!("trajectory.period_s={t}"),
        "trajectory.ramp_s=1.0".into(),
        "duration_s=4.0".into(),
    ]
}

/// `comanip compare` on `scene` (into `out_dir(name)`, removed afterwards): the run must
/// complete; its comparison figures.
fn compared(scene: comanip::scene::Scene, name: &str) -> comanip::sim::compare::CompareSummary {
    let dir = common::out_dir(name);
    let outputs = comanip::record::Outputs::new(&dir, false, false);
    let opts = comanip::run::RunOptions {
        compare: true,
        ..Default::default()
    };
    let s = comanip::run::run(&scene, &outputs, &opts).unwrap();
    common::discard(&dir);
    assert_eq!(s.status, "completed", "{name}");
    s.compare.expect("a comparison")
}

#[test]
fn rapier_grasp_wrenches_match_the_analytic_reference_in_motion() {
    println!(
        "{:>2} {:>22} {:>10} {:>10} {:>10} {:>10} {:>11}",
        "N", "motion", "f RMS", "f max", "m RMS", "m max", "int RMS [N]"
    );
    // 12 robots on the paper's 5 kg object: rapier solves the grasp rows exactly (`auto`, issue 28).
    for n in [2usize, 3, 6, 12] {
        for (r, t, label) in [
            (0.1, 4.0, "slow: r 0.1 m, T 4 s"),
            (0.5, 3.8, "r 0.5 m, T 3.8 s"),
            (1.5, 3.8, "paper: r 1.5 m, T 3.8 s"),
        ] {
            let mut o = circle(r, t);
            o.push(format!("team.n={n}"));
            let o: Vec<&str> = o.iter().map(String::as_str).collect();
            let c = compared(common::hold_scene(&o), &format!("compare_{n}_{r}"));
            println!(
                "{n:>2} {label:>22} {:>10.2e} {:>10.2e} {:>10.2e} {:>10.2e} {:>11.3e}",
                c.compare_force_rms_rel,
                c.compare_force_max_rel,
                c.compare_moment_rms_rel,
                c.compare_moment_max_rel,
                c.compare_internal_rms_N
            );
            // The aim of the issue: RMS below 1 %, max below 5 % of the RMS wrench.
            assert!(c.compare_force_rms_rel < 0.01 && c.compare_moment_rms_rel < 0.01);
            assert!(c.compare_force_max_rel < 0.05 && c.compare_moment_max_rel < 0.05);
            assert!(c.compare_grasp_moment_rms_rel < 0.01 && c.compare_grasp_moment_max_rel < 0.05);
            assert_eq!(c.compare_singular_ticks, 0);
        }
    }
}

/// The analytic integrator and rapier from the same state with the same torques, over 1 s of
/// the paper's circle; and the analytic integrator's energy balance.
#[test]
fn analytic_integrator_follows_rapier_and_balances_energy() {
    let o = circle(1.5, 3.8);
    let o: Vec<&str> = o.iter().map(String::as_str).collect();
    // The analytic integrator's own state beside the world's (rapier's), from the same start.
    let mut sim: Option<(AnalyticSim, TeamModel, TeamState)> = None;
    let mut worst_pos: f64 = 0.0;
    let mut worst_q: f64 = 0.0;
    let (mut work, mut e0, mut e1) = (0.0, 0.0, 0.0);
    common::drive(&o, 1000, |tick, w, tau, f_h, stepped| {
        let (sim, team, s) = sim.get_or_insert_with(|| {
            (
                AnalyticSim::new(w.model().dt),
                w.model().team.clone(),
                w.state().chain.clone(),
            )
        });
        if !stepped {
            if tick == 0 {
                let (k, p) = energy(team, s);
                e0 = k + p;
            }
            // Power of the joint torques and of the human over the step (velocities after the
            // step: the semi-implicit scheme's own work).
            sim.step(team, s, tau, f_h);
            let joint_power: f64 = tau.iter().zip(&s.qd).map(|(t, qd)| t.dot(qd)).sum();
            let (_, v_h) = w.model().human_point(s);
            work += (joint_power + f_h.dot(&v_h)) * sim.dt;
            let (k, p) = energy(team, s);
            e1 = k + p;
        } else {
            let st = &w.state().chain;
            worst_pos =
                worst_pos.max((st.x_wo.translation.vector - s.x_wo.translation.vector).norm());
            for (a, b) in st.q.iter().zip(&s.q) {
                worst_q = worst_q.max((a - b).amax());
            }
        }
    });
    let moved = sim.as_ref().unwrap().2.x_wo.translation.vector - Vec3::new(0.0, 0.0, 0.94);
    println!(
        "over 1 s of the paper's circle (object moved {:.3} m): |p_o,rapier − p_o,analytic| ≤ {worst_pos:.2e} m (limit 1e-3), \
         joints ≤ {worst_q:.2e} (limit 1e-2); energy: ΔE = {:.3} J vs work {work:.3} J, mismatch {:.2e} J = {:.2e} of the work (limit 2 %)",
        moved.norm(),
        e1 - e0,
        (e1 - e0 - work).abs(),
        (e1 - e0 - work).abs() / work.abs()
    );
    assert!(worst_pos < 1e-3 && worst_q < 1e-2);
    assert!((e1 - e0 - work).abs() < 0.02 * work.abs());
}

/// Each engine measures the grasps' separations in its own kinematics: rapier from its link
/// bodies, the analytic engine from the model's forward kinematics. At rapier's state, while
/// the human pushes, the two agree per grasp.
#[test]
fn both_engines_measure_the_same_grasp_separations() {
    let mut worst_d: f64 = 0.0;
    let mut worst_a: f64 = 0.0;
    let mut largest: f64 = 0.0;
    let mut analytic = vec![];
    common::drive(
        &["human.desired_position_m=[0.3,-0.2,1.0]"],
        300,
        |_, w, _, _, stepped| {
            if !stepped {
                return;
            }
            grasp_separations_into(&w.model().team, &w.state().chain, &mut analytic);
            for (r, a) in w.truth().separations.iter().zip(&analytic) {
                worst_d = worst_d.max((r.0 - a.0).abs());
                worst_a = worst_a.max((r.1 - a.1).abs());
                largest = largest.max(r.0);
            }
        },
    );
    println!(
        "rapier vs analytic separations over 0.3 s (largest {largest:.2e} m): position {worst_d:.2e} m, \
         angle {worst_a:.2e} rad (limit 1e-12)"
    );
    assert!(
        largest > 1e-9,
        "the grasps must be loaded for the comparison to mean something"
    );
    assert!(worst_d < 1e-12 && worst_a < 1e-12);
}

/// The analytic engine runs a scene end to end with the same sensors, agents, recording and
/// summary, and gives the same findings as rapier.
#[test]
fn analytic_engine_runs_the_scene_like_rapier() {
    let common_o = ["duration_s=3.0", "human.desired_position_m=[0.2,-0.1,0.94]"];
    let (r, _) = common::run_hold("engine_rapier", &common_o);
    let mut o = common_o.to_vec();
    o.push("physics.engine=\"analytic\"");
    let (a, m) = common::run_hold("engine_analytic", &o);
    println!(
        "rapier / analytic: object moved {:.3e} / {:.3e} m; separation {:.1e} / {:.1e} m; Newton residual {:.1e} / {:.1e} N; \
         ĥ_h error final {:.3?} / {:.3?} N; ĥ_int error {:.3?} / {:.3?}; RTF {:.1} / {:.1}",
        r.max_object_displacement_m,
        a.max_object_displacement_m,
        r.max_grasp_separation_m,
        a.max_grasp_separation_m,
        r.max_newton_residual_force_N,
        a.max_newton_residual_force_N,
        r.human_wrench_est_error_final_N,
        a.human_wrench_est_error_final_N,
        r.internal_wrench_est_error_final_N,
        a.internal_wrench_est_error_final_N,
        r.real_time_factor,
        a.real_time_factor
    );
    assert_eq!(a.status, "completed");
    assert!(a.max_grasp_separation_m < 1e-6 && a.max_newton_residual_force_N < 1e-6);
    assert!(
        (a.max_object_displacement_m - r.max_object_displacement_m).abs()
            < 0.1 * r.max_object_displacement_m
    );
    let (eh_r, eh_a) = (
        r.human_wrench_est_error_final_N.unwrap(),
        a.human_wrench_est_error_final_N.unwrap(),
    );
    assert!(eh_a < 3.0 && (eh_a - eh_r).abs() < 0.5);
    assert!(m.rows.iter().all(|row| row.iter().all(|v| v.is_finite())));
}

/// Issue 13, item 5: the structured solve (per-robot blocks, Woodbury through the object's
/// 6 × 6 block) solves the constrained equations — A ν̇ = b and M_i q̈_i = Q_i + J_iᵀλ_i, checked
/// by [`residuals`] — to rounding, and is the dense pseudo-inverse solution, at random states,
/// torques and human forces (with and without Baumgarte's terms), for N = 3, 6 and 12, to
/// 1e-9. (The dense route once left residuals of 5e-6 at N = 12 and 1e-4 at one N = 3 state:
/// nalgebra's SVD occasionally returns factors that miss the matrix, dimforge/nalgebra#1172;
/// `accurate_svd` checks the reconstruction and then tries the SVD of the transpose and of
/// the matrix with its rows or its columns reversed.) At a
/// singular configuration the structured solve falls back to the dense route, which reports
/// the rank deficit.
#[test]
fn the_structured_solve_is_the_dense_one() {
    use comanip::analytic::{UkSolution, residuals, solve_dense};
    use comanip::math::Vec3;
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(13);
    for n in [3usize, 6, 12] {
        let scene = common::run_paper_scene(&[
            &format!("team.n={n}"),
            "graph.topology=\"complete\"",
            &format!("object.mass_kg={}", 5.0 * n as f64 / 3.0),
        ]);
        let (team, initial) = comanip::setup::team(&scene).expect("team");
        let (mut worst_diff, mut worst_res, mut worst_dense_res) = (0.0f64, 0.0f64, 0.0f64);
        for trial in 0..20 {
            let mut state = initial.clone();
            for i in 0..n {
                for k in 0..state.q[i].len() {
                    state.q[i][k] += rng.random_range(-0.05..0.05);
                    state.qd[i][k] = rng.random_range(-0.5..0.5);
                }
            }
            state.v_o = Vec3::from_fn(|_, _| rng.random_range(-0.3..0.3));
            state.w_o = Vec3::from_fn(|_, _| rng.random_range(-0.3..0.3));
            let tau: Vec<_> = (0..n)
                .map(|_| nalgebra::DVector::from_fn(8, |_, _| rng.random_range(-200.0..200.0)))
                .collect();
            let f_h = Vec3::from_fn(|_, _| rng.random_range(-30.0..30.0));
            let stab = (trial % 2 == 0).then_some(comanip::analytic::Baumgarte {
                omega: 200.0,
                zeta: 1.0,
            });
            let a = solve(&team, &state, &tau, &f_h, stab);
            let b = solve_dense(&team, &state, &tau, &f_h, stab);
            assert_eq!(b.rank, b.rows, "a regular configuration");
            let scale_q = b.qdd.iter().map(|q| q.amax()).fold(1.0, f64::max);
            let scale_f = b.grasp.iter().map(|g| g.force.amax()).fold(1.0, f64::max);
            let mut e = (a.a_o - b.a_o).amax().max((a.alpha_o - b.alpha_o).amax()) / scale_q;
            for i in 0..n {
                e = e.max((&a.qdd[i] - &b.qdd[i]).amax() / scale_q);
                e = e.max((a.grasp[i].force - b.grasp[i].force).amax() / scale_f);
                e = e.max((a.grasp[i].couple - b.grasp[i].couple).amax() / scale_f);
            }
            let rel = |s: &UkSolution| {
                let (c, d) = residuals(&team, &state, &tau, stab, s);
                (c / scale_q).max(d / scale_f)
            };
            worst_diff = worst_diff.max(e);
            worst_res = worst_res.max(rel(&a));
            worst_dense_res = worst_dense_res.max(rel(&b));
        }
        let limit = 1e-9;
        println!(
            "N = {n}: structured vs dense {worst_diff:.2e} (limit {limit:.0e}); residuals \
             relative to the largest q̈ and grasp force: structured {worst_res:.2e} (limit \
             1e-10), dense {worst_dense_res:.2e}"
        );
        assert!(
            worst_res < 1e-10,
            "N = {n}: structured residual {worst_res:.2e}"
        );
        assert!(
            worst_diff < limit,
            "N = {n}: structured vs dense {worst_diff:.2e}"
        );
    }
    // A singular chain: grasps on the first body of every robot (the carriage, moved by the
    // base's x joint alone), so every J_i has rank 1 and no D_i is invertible.
    let scene = common::run_paper_scene(&[]);
    let (mut team, state) = comanip::setup::team(&scene).expect("team");
    team.ee_bodies = vec![0; team.robots()];
    let tau = vec![nalgebra::DVector::zeros(8); 3];
    let a = solve(&team, &state, &tau, &Vec3::zeros(), None);
    let b = solve_dense(&team, &state, &tau, &Vec3::zeros(), None);
    println!(
        "grasps on the carriage: rank {}/{} (dense {}/{})",
        a.rank, a.rows, b.rank, b.rows
    );
    assert!(b.singular(), "a chain of rank-1 grasps is singular");
    assert_eq!(
        a.rank, b.rank,
        "the structured solve fell back to the dense route"
    );
}

/// `comanip compare scenes/paper.toml` (issue 10, item 6), the whole 20 s study: rapier's grasp
/// forces, its moments at Σ_h (where a grasp's RMS moment is only ~1 N·m, so a force error at
/// the grasp weighs through the 1–2 m lever, src/sim/compare.rs) and about each grasp's own
/// point, against Udwadia–Kalaba at the same state and torques.
#[test]
fn the_papers_study_rapier_wrenches_match_udwadia_kalaba() {
    let c = compared(common::run_paper_scene(&[]), "compare_paper");
    println!(
        "paper, 20 s: force RMS {:.2e} (limit 1e-2), max {:.2e} (5e-2); moment at Σ_h RMS {:.2e} (1e-2), max {:.2e}; at the grasp RMS {:.2e} (1e-2), max {:.2e} (5e-2); internal RMS {:.3} N",
        c.compare_force_rms_rel,
        c.compare_force_max_rel,
        c.compare_moment_rms_rel,
        c.compare_moment_max_rel,
        c.compare_grasp_moment_rms_rel,
        c.compare_grasp_moment_max_rel,
        c.compare_internal_rms_N
    );
    assert!(c.compare_force_rms_rel <= 0.01 && c.compare_force_max_rel <= 0.05);
    assert!(c.compare_moment_rms_rel <= 0.01);
    assert!(c.compare_grasp_moment_rms_rel <= 0.01 && c.compare_grasp_moment_max_rel <= 0.05);
    assert_eq!(c.compare_singular_ticks, 0);
    use common::figures::sig3;
    let md = format!(
        "| `comanip compare scenes/paper.toml`, 20 s, relative to the RMS wrench | RMS | max | limit (RMS / max) |\n\
         |---|---|---|---|\n\
         | grasp force | {} | {} | 0.01 / 0.05 |\n\
         | grasp moment about Σ_h | {} | {} | 0.01 / – |\n\
         | grasp moment about the grasp | {} | {} | 0.01 / 0.05 |\n\
         | internal wrench [N] | {} | – | – |\n",
        sig3(Some(c.compare_force_rms_rel)),
        sig3(Some(c.compare_force_max_rel)),
        sig3(Some(c.compare_moment_rms_rel)),
        sig3(Some(c.compare_moment_max_rel)),
        sig3(Some(c.compare_grasp_moment_rms_rel)),
        sig3(Some(c.compare_grasp_moment_max_rel)),
        sig3(Some(c.compare_internal_rms_N)),
    );
    common::figures::publish(
        "docs/study.md",
        "study-compare",
        "--test analytic the_papers_study_rapier_wrenches_match_udwadia_kalaba",
        &md,
    );
}

/// What the compare needs, each undone alone on the 20 s study (the figures are published
/// in docs/study.md):
/// - rapier's own semi-implicit Coriolis step (`physics.coriolis = "implicit"`): the robots'
///   free accelerations use M + dt ∂c/∂q̇, so every grasp force is off the continuous one
///   wherever the arms move;
/// - the human input as a step at `gains.observer_settle_s` (`gains.human_input_ramp_s = 0`):
///   the team's torques step in one tick and PGS, warm-started from the tick before, misses
///   the grasp forces for a few ticks.
#[test]
fn the_compare_needs_the_explicit_step_and_the_fade_in() {
    let mut md = String::from(
        "| undone alone | force RMS | force max | moment about Σ_h RMS |\n|---|---|---|---|\n",
    );
    for (name, key) in [
        ("implicit_coriolis", "physics.coriolis=\"implicit\""),
        ("input_step", "gains.human_input_ramp_s=0"),
    ] {
        let c = compared(common::run_paper_scene(&[key]), &format!("compare_{name}"));
        println!(
            "{key}: force RMS {:.2e}, max {:.2e}; moment at Σ_h RMS {:.2e}",
            c.compare_force_rms_rel, c.compare_force_max_rel, c.compare_moment_rms_rel
        );
        assert!(c.compare_moment_rms_rel > 0.01, "{name}");
        use common::figures::sig3;
        md.push_str(&format!(
            "| `{key}` | {} | {} | {} |\n",
            sig3(Some(c.compare_force_rms_rel)),
            sig3(Some(c.compare_force_max_rel)),
            sig3(Some(c.compare_moment_rms_rel)),
        ));
    }
    common::figures::publish(
        "docs/study.md",
        "study-compare-undone",
        "--test analytic the_compare_needs_the_explicit_step_and_the_fade_in",
        &md,
    );
}
