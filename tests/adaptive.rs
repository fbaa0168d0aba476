//! The adaptive law (41)–(47) in the rapier closed loop: with x_v = x_r,d it holds the team and
//! tracks the paper's circle, its update (47) lowers the tracking error, the joint speed
//! limits are counted; and the paper's study (`scenes/paper.toml`) shows the paper's findings
//! in rapier and on the analytic engine.

mod common;

fn tracking_error(
    m: &common::Metrics,
    t0: f64,
    r: f64,
    period: f64,
    ramp: f64,
    centre_x: f64,
) -> f64 {
    let t = m.time();
    let (x, y) = (
        m.column("plots/object/position/x"),
        m.column("plots/object/position/y"),
    );
    let w = 2.0 * std::f64::consts::PI / period;
    t.iter()
        .zip(x.iter().zip(&y))
        .filter(|(t, _)| **t >= t0)
        .map(|(t, (x, y))| {
            // x_r,d one tick ahead of the recorded state (the state after the step).
            let phi = if *t < ramp {
                0.5 * w * t * t / ramp
            } else {
                w * (t - 0.5 * ramp)
            };
            ((x - (centre_x + r * phi.cos())).powi(2) + (y - r * phi.sin()).powi(2)).sqrt()
        })
        .fold(0.0, f64::max)
}

#[test]
fn adaptive_law_holds_the_team_and_tracks_the_circle() {
    let base = [
        "team.low_level=\"adaptive\"",
        "team.leader_layer=\"reference\"",
    ];
    let mut o = base.to_vec();
    o.push("duration_s=3.0");
    let (s, _) = common::run_hold("adaptive_hold", &o);
    println!(
        "hold: object moved {:.3e} m, saturated ticks {:?}, ĥ_int error final {:.2?}",
        s.max_object_displacement_m, s.saturation_ticks, s.internal_wrench_est_error_final_N
    );
    assert!(s.max_object_displacement_m < 0.02);
    assert!(s.saturation_ticks.iter().all(|&k| k == 0));
    for adaptation in [true, false] {
        let mut o = base.to_vec();
        let a = format!("gains.adaptation={adaptation}");
        o.extend_from_slice(&[
            "duration_s=6.0",
            "trajectory.kind=\"circle\"",
            "trajectory.centre_m=[-1.5,0.0,0.94]",
            "trajectory.ramp_s=1.0",
            &a,
        ]);
        let (s, m) = common::run_hold(&format!("adaptive_circle_{adaptation}"), &o);
        let e = tracking_error(&m, 1.0, 1.5, 3.8, 1.0, -1.5);
        println!(
            "circle r 1.5 m, T 3.8 s, adaptation {adaptation}: object within {e:.3} m of x_r,d after 1 s; saturated ticks {:?}",
            s.saturation_ticks
        );
        assert_eq!(s.status, "completed");
        assert!(e < 0.05);
        // The summary's figures of the adaptive law (issue 6, item 7) are there and sane.
        println!(
            "  summary: tracking pos final {:.4?} m (rms {:.4?}), vel final {:.4?} m/s, ‖h_int‖ final {:.2?} N, ‖τ‖ max {:.0}, adaptation {:?}",
            s.tracking_error_pos_final_m,
            s.tracking_error_pos_rms_m,
            s.tracking_error_vel_final_mps,
            s.internal_wrench_error_final_N,
            s.control_norm_max,
            s.adaptation
        );
        assert!(s.tracking_error_pos_final_m.is_some_and(|v| v < 0.05));
        assert_eq!(s.adaptation, Some(adaptation));
    }
}

/// The diagnosis behind `gains.admittance_filter_s` (README): with the leader's layer reading
/// the true human force (a diagnostic) the study closes without that low-pass — the confidence
/// index rises at the paper's time, every robot's estimates stay accurate, the followers track
/// x_v — so the loop through the leader's own ^lĥ_h is what needs the filter.
#[test]
fn shared_control_loop_closes_with_the_true_human_force() {
    let (s, _) = common::run_paper(
        "adaptive_shared_oracle",
        &[
            "gains.leader_true_human_force=true",
            "gains.admittance_filter_s=0.0",
            "duration_s=10.0",
        ],
    );
    println!(
        "t_c {:?} s; ĥ_h error final {:.3?} N, ĥ_int {:.3?}, follower pose error {:.4?}; saturated ticks {:?}; object moved {:.2} m",
        s.t_confidence_s,
        s.human_wrench_est_error_final_N,
        s.internal_wrench_est_error_final_N,
        s.trajectory_est_pose_error_final,
        s.saturation_ticks,
        s.max_object_displacement_m
    );
    assert!(s.t_confidence_s.is_some_and(|t| (0.15..=0.4).contains(&t)));
    assert!(s.human_wrench_est_error_final_N.unwrap() < 3.0);
    assert!(s.trajectory_est_pose_error_final.unwrap() < 0.05);
    assert!(s.max_object_displacement_m > 1.0);
}

/// scenes/paper.toml: the paper's study closed with every robot on its own data, in rapier and
/// on the analytic engine, shows the paper's findings: the confidence index rises at the
/// paper's time (Fig. 7); the human-wrench estimate converges (Fig. 9 top) and the internal
/// wrench error settles in a band (Fig. 9 bottom); the tracking errors converge (Fig. 10);
/// the circle shrinks while the human is stiff (Fig. 8).
#[test]
fn the_papers_study_closes_on_both_engines() {
    for engine in ["rapier", "analytic"] {
        study(engine);
    }
}

/// Sorted values of `v` at times in [t0, t1).
fn window(t: &[f64], v: &[f64], t0: f64, t1: f64) -> Vec<f64> {
    let mut w: Vec<f64> = t
        .iter()
        .zip(v)
        .filter(|(t, _)| **t >= t0 && **t < t1)
        .map(|(_, v)| *v)
        .collect();
    w.sort_by(f64::total_cmp);
    w
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

fn study(engine: &str) {
    let analytic;
    let (s, m) = if engine == "rapier" {
        common::paper_default()
    } else {
        let engine_override = format!("physics.engine=\"{engine}\"");
        analytic = common::run_paper(&format!("study_{engine}"), &[&engine_override]);
        &analytic
    };
    let t = m.time();
    let (x, y) = (
        m.column("plots/human/position/x"),
        m.column("plots/human/position/y"),
    );
    let radius = |t0: f64, t1: f64| {
        t.iter()
            .zip(x.iter().zip(&y))
            .filter(|(t, _)| **t >= t0 && **t < t1)
            .map(|(_, (x, y))| (x * x + y * y).sqrt())
            .fold(0.0, f64::max)
    };
    let (soft, stiff) = (radius(8.5, 12.0), radius(4.0, 7.5));
    // Worst robot's ‖^iĥ_h − h_h‖ and the stacked ‖h_int − h_int^d‖ (h_int^d = 0) per tick.
    let per_robot = |name: &str| -> Vec<Vec<f64>> {
        (1..=3)
            .map(|r| m.column(&format!("plots/robot_{r}/{name}")))
            .collect()
    };
    let (he, hi) = (
        per_robot("human_wrench_est_error_N"),
        per_robot("internal_wrench_N"),
    );
    let worst_he: Vec<f64> = (0..t.len())
        .map(|k| he.iter().map(|c| c[k]).fold(0.0, f64::max))
        .collect();
    let h_int: Vec<f64> = (0..t.len())
        .map(|k| hi.iter().map(|c| c[k] * c[k]).sum::<f64>().sqrt())
        .collect();
    let (he_early, he_late) = (
        window(&t, &worst_he, 0.0, 1.0),
        window(&t, &worst_he, 1.0, 20.0),
    );
    let hi_late = window(&t, &h_int, 1.0, 20.0);
    let sat: u64 = s.saturation_ticks.iter().sum();
    println!(
        "{engine}: t_c {:?} s (paper ≈ 0.22); worst ‖ĥ_h − h_h‖: max {:.0} N in [0, 1) s, median {:.2} N and 90th percentile {:.1} N over [1, 20) s, \
         final {:.2?} N; ĥ_int error final {:.2?} N; ‖h_int‖ median {:.1} N, 90th percentile {:.1} N over [1, 20) s, final {:.1?} N; \
         followers {:.4?} m; ‖p_v − p_o‖ rms {:.4?} m, final {:.4?} m; ‖ṗ_v − ṗ_o‖ rms {:.4?} m/s, final {:.4?} m/s; \
         radius {soft:.2} m soft vs {stiff:.2} m stiff; saturated {sat} of {} robot-ticks",
        s.t_confidence_s,
        he_early.last().unwrap(),
        quantile(&he_late, 0.5),
        quantile(&he_late, 0.9),
        s.human_wrench_est_error_final_N,
        s.internal_wrench_est_error_final_N,
        quantile(&hi_late, 0.5),
        quantile(&hi_late, 0.9),
        s.internal_wrench_error_final_N,
        s.trajectory_est_pose_error_final,
        s.tracking_error_pos_rms_m,
        s.tracking_error_pos_final_m,
        s.tracking_error_vel_rms_mps,
        s.tracking_error_vel_final_mps,
        3 * s.ticks
    );
    assert_eq!(s.status, "completed");
    // Fig. 7: t_c within [0.15, 0.4] s.
    assert!(s.t_confidence_s.is_some_and(|t| (0.15..=0.4).contains(&t)));
    // Fig. 9 top: the estimate converges, its last second far below the start-up transient
    // (its absolute limits are issue 10's, checked below).
    let he_final = s.human_wrench_est_error_final_N.unwrap();
    assert!(he_final < 0.2 * he_early.last().unwrap());
    // Fig. 9 bottom: after the first second the internal wrench stays in a band, 90 % of the
    // ticks within 5 N (measured 2.9 N on both engines, seed 1; the final second's limit is
    // issue 10's, below).
    assert!(quantile(&hi_late, 0.9) < 5.0);
    // Fig. 10: the tracking errors converge, the last second below the run's RMS (the absolute
    // limits are issue 10's, below).
    let (p_rms, p_fin) = (
        s.tracking_error_pos_rms_m.unwrap(),
        s.tracking_error_pos_final_m.unwrap(),
    );
    let (v_rms, v_fin) = (
        s.tracking_error_vel_rms_mps.unwrap(),
        s.tracking_error_vel_final_mps.unwrap(),
    );
    assert!(p_fin < p_rms && v_fin < v_rms);
    // The relay gives every follower the leader's χ_v exactly (measured 0.0000 m).
    assert!(s.trajectory_est_pose_error_final.unwrap() < 1e-3);
    // Issue 10, items 1–3 (Theorem 1, Figs. 9–10), from the summary keys.
    let key = |name: &str, v: Option<f64>, limit: f64| {
        let v = v.unwrap_or(f64::INFINITY);
        println!("{engine}: {name} = {v:.4} (limit {limit})");
        assert!(v <= limit, "{engine}: {name} = {v} > {limit}");
    };
    key(
        "internal_wrench_error_final_N",
        s.internal_wrench_error_final_N,
        2.0,
    );
    key(
        "internal_wrench_error_p50_N",
        s.internal_wrench_error_p50_N,
        5.0,
    );
    key(
        "tracking_error_pos_final_m",
        s.tracking_error_pos_final_m,
        0.005,
    );
    key(
        "tracking_error_pos_rms_m",
        s.tracking_error_pos_rms_m,
        0.015,
    );
    key(
        "tracking_error_vel_final_mps",
        s.tracking_error_vel_final_mps,
        0.02,
    );
    key(
        "tracking_error_z_final_m",
        s.tracking_error_z_final_m,
        0.002,
    );
    key(
        "human_wrench_est_error_final_N",
        s.human_wrench_est_error_final_N,
        1.5,
    );
    key(
        "human_wrench_est_error_p90_N",
        s.human_wrench_est_error_p90_N,
        3.0,
    );
    key(
        "human_wrench_est_error_max_N",
        s.human_wrench_est_error_max_N,
        100.0,
    );
    // Fig. 8: the circle shrinks while the human is stiff.
    assert!(stiff < 0.8 * soft);
    assert!(s.velocity_limit_ticks.iter().all(|&k| k == 0));
    assert!(
        sat < 3 * s.ticks / 100,
        "saturation in under 1 % of the robot-ticks"
    );
}

/// The adaptive law helps (issue 6): the same seeded ±5 % model error, the team tracking the
/// robots' circle (x_v = x_r,d, no human: the model error, not the human's pull, sets the
/// error there) — with the parameter update (47) the tracking errors are smaller than
/// without. In the full study, where the human's uncompensated pull dominates, the update
/// still lowers the RMS error (printed and checked too).
#[test]
fn adaptation_lowers_the_tracking_error() {
    let circle = [
        "team.leader_layer=\"reference\"",
        "human.enabled=false",
        "trajectory.ramp_s=1.0",
        "duration_s=10.0",
    ];
    let errors = |s: &comanip::run::Summary| {
        assert_eq!(s.status, "completed");
        (
            s.tracking_error_pos_rms_m.unwrap(),
            s.tracking_error_pos_final_m.unwrap(),
            s.tracking_error_vel_final_mps.unwrap(),
        )
    };
    let run = |name: &str, adaptation: bool, base: &[&str]| {
        let a = format!("gains.adaptation={adaptation}");
        let mut o = base.to_vec();
        o.push(&a);
        errors(&common::run_paper(name, &o).0)
    };
    let on = run("adapt_circle_on", true, &circle);
    let off = run("adapt_circle_off", false, &circle);
    println!(
        "robots' circle, ±5 % model error: ‖p_v − p_o‖ rms {:.4} vs {:.4} m, final {:.4} vs {:.4} m; ‖ṗ_v − ṗ_o‖ final {:.4} vs {:.4} m/s (adaptation on vs off)",
        on.0, off.0, on.1, off.1, on.2, off.2
    );
    // Each at least 15 % lower.
    assert!(on.0 < 0.85 * off.0 && on.1 < 0.85 * off.1 && on.2 < 0.85 * off.2);
    let study = &common::paper_default().0;
    assert_eq!(study.adaptation, Some(true));
    let on = errors(study);
    let off = run("adapt_study_off", false, &[]);
    println!(
        "the study: ‖p_v − p_o‖ rms {:.4} vs {:.4} m, final {:.4} vs {:.4} m (adaptation on vs off)",
        on.0, off.0, on.1, off.1
    );
    assert!(on.0 < off.0);
}

/// The joint speed limits are reported, not hidden: a circle twice as fast as the bases can
/// go (r = 1.5 m, T = 1.6 s: 5.9 m/s against the URDF's 3 m/s) makes the adaptive law scale
/// q̇_r down to the limits, and the summary counts those ticks per robot in
/// `velocity_limit_ticks` (the paper's study has none: checked in the study test).
#[test]
fn joint_speed_limits_are_respected_and_counted() {
    let (s, _) = common::run_paper(
        "speed_limits",
        &[
            "team.leader_layer=\"reference\"",
            "human.enabled=false",
            "trajectory.period_s=1.6",
            "trajectory.ramp_s=0.5",
            "duration_s=2.0",
        ],
    );
    println!(
        "velocity-limited ticks {:?}, torque-saturated ticks {:?} of {}",
        s.velocity_limit_ticks, s.saturation_ticks, s.ticks
    );
    assert!(s.velocity_limit_ticks.iter().all(|&k| k > 100));
}

/// `gains.human_share_filter_s` with the model share of term c (the paper's −(1/N)^iĥ_h,
/// through a 0.2 s low-pass): with the robots compensating their share of the human's pull,
/// the study's tracking errors fall well below those without it (which leaves the pull to the
/// feedback). Measured: RMS 0.69 vs 2.05 cm, last second 3.2 vs 8.4 mm, ‖h_int‖ RMS 2.6 vs 5.3 N.
#[test]
fn the_human_share_lowers_the_studys_tracking_error() {
    let model = "gains.external_share=\"model\"";
    let (with, _) = common::run_paper(
        "study_human_share",
        &[model, "gains.human_share_filter_s=0.2"],
    );
    let (without, _) = common::run_paper("study_no_human_share", &[model]);
    let f = |s: &comanip::run::Summary| {
        (
            s.tracking_error_pos_rms_m.unwrap(),
            s.tracking_error_pos_final_m.unwrap(),
            s.internal_wrench_error_rms_N.unwrap(),
        )
    };
    let (a, b) = (f(&with), f(&without));
    println!(
        "with vs without the human share: ‖p_v − p_o‖ rms {:.4} vs {:.4} m, final {:.4} vs {:.4} m; \
         ‖h_int‖ rms {:.1} vs {:.1} N; t_c {:?} vs {:?} s",
        a.0, b.0, a.1, b.1, a.2, b.2, with.t_confidence_s, without.t_confidence_s
    );
    assert_eq!(with.status, "completed");
    assert!(a.0 < 0.5 * b.0 && a.1 < 0.5 * b.1 && a.2 < b.2);
}

/// Why `human_params_rel_error_xy_final` cannot reach 0.1 with Table 2's λ = 0.998: the RLS
/// (13)–(15) itself, fed the *true* human force and the object's true Σ_h motion of the study
/// (no estimation error, no filter), still carries the 400 → 50 N/m ramp of [17, 18] s into
/// the last second (exponential forgetting keeps λ^1500 ≈ 5 % of the ramp's data at 19.5 s).
/// λ = 0.995 forgets it. Measured: 0.20 at λ = 0.998, 0.05 at λ = 0.995, on ideal data.
#[test]
fn the_rls_forgetting_of_table_2_limits_the_final_human_parameter_error() {
    use comanip::control::human_rls::{HumanRls, Pi};
    use comanip::math::Vec3;
    use comanip::run::human_params_rel_error_xy;
    let (_, m) = common::paper_default();
    let t = m.column("time_s");
    let col3 = |base: &str| -> Vec<Vec3> {
        let c: Vec<Vec<f64>> = ["x", "y", "z"]
            .iter()
            .map(|a| m.column(&format!("{base}/{a}")))
            .collect();
        (0..t.len())
            .map(|k| Vec3::new(c[0][k], c[1][k], c[2][k]))
            .collect()
    };
    // Σ_h is the object's centre here (grasp point 0): its position and velocity.
    let (p, v, f) = (
        col3("plots/object/position"),
        col3("plots/object/velocity"),
        col3("plots/human/force"),
    );
    const NAMES: [&str; 9] = [
        "d_x", "d_y", "d_z", "k_x", "k_y", "k_z", "kp_x", "kp_y", "kp_z",
    ];
    let truth: Vec<Vec<f64>> = NAMES
        .iter()
        .map(|n| m.column(&format!("plots/leader/pi_true/{n}")))
        .collect();
    let truth_at = |k: usize| -> [f64; 9] { std::array::from_fn(|i| truth[i][k]) };
    let final_error = |lambda: f64| {
        let mut rls = HumanRls::new(
            Pi::from_column_slice(&truth_at(0)),
            1e4,
            lambda,
            0.1,
            0.5,
            0.2,
            1e-3,
        );
        let (mut sum, mut count) = (0.0, 0);
        for k in 0..t.len() {
            rls.update(&p[k], &v[k], &f[k]);
            if t[k] > t[t.len() - 1] - 1.0 {
                let hat: [f64; 9] = std::array::from_fn(|i| rls.pi[i]);
                sum += human_params_rel_error_xy(&hat, &truth_at(k));
                count += 1;
            }
        }
        sum / count as f64
    };
    let (table2, faster) = (final_error(0.998), final_error(0.995));
    println!(
        "ideal-data RLS, xy relative error over the last second: {table2:.3} at λ = 0.998 \
         (Table 2), {faster:.3} at λ = 0.995 (issue 10 asks ≤ 0.1)"
    );
    assert!(table2 > 0.1 && faster < 0.1);
}

/// Issue 10, item 7: what the study keeps beside the paper's letter, each shown failing at the
/// letter (the run stops as diverged) while the committed scene
/// meets the figures (`the_papers_study_closes_on_both_engines`): the admittance's
/// low-pass, the bound on ‖p̈_v‖, the synchronised relay, the weight of Δ̂u_f in ρ and the
/// low-pass on the measured term c. When each run fails is published in docs/study.md.
#[test]
fn the_letter_fails_where_the_study_departs_from_it() {
    let mut md = String::from(
        "| the study's choice | the paper's letter | the letter's run |\n|---|---|---|\n",
    );
    for (name, choice, letter, overrides) in [
        (
            "no_admittance_filter",
            "the admittance's low-pass (`gains.admittance_filter_s`)",
            "none, `= 0`",
            vec!["gains.admittance_filter_s=0", "duration_s=1.5"],
        ),
        (
            "no_accel_limit",
            "the bound on ‖p̈_v‖ (`gains.virtual_accel_limit_mps2`)",
            "none, `= 0`",
            vec!["gains.virtual_accel_limit_mps2=0", "duration_s=3"],
        ),
        (
            "observer_39",
            "the synchronised relay (`gains.follower_observer = \"relay\"`)",
            "the observer (39), `\"finite_time\"`",
            vec!["gains.follower_observer=\"finite_time\"", "duration_s=10"],
        ),
        (
            "du_f_unit_weight",
            "Δ̂u_f's weight in ρ (`gains.k_f_velocity`)",
            "`= 1`",
            vec!["gains.k_f_velocity=1", "duration_s=6"],
        ),
        (
            "term_c_20ms",
            "the low-pass on the measured term c (`gains.external_share_filter_s`)",
            "a fast one, `= 0.02`",
            vec!["gains.external_share_filter_s=0.02", "duration_s=1.5"],
        ),
    ] {
        let (s, _) = common::run_paper(&format!("letter_{name}"), &overrides);
        println!(
            "{name}: {} after {:.3} s: {:?}",
            s.status, s.sim_time_s, s.error
        );
        assert_eq!(s.status, "failed", "{name}");
        md.push_str(&format!(
            "| {choice} | {letter} | {} at {} s |\n",
            s.status,
            common::figures::sig3(Some(s.sim_time_s))
        ));
    }
    common::figures::publish(
        "docs/study.md",
        "study-letter",
        "--test adaptive the_letter_fails_where_the_study_departs_from_it",
        &md,
    );
}

/// Issue 10, item 5: t_c is in [0.15, 0.30] s and items 1–3 hold for every seed 1–8 of the
/// committed scene (the full 20 s runs, rapier; each seed draws its own robot- and object-model
/// errors and human prior). The test prints every seed's figures against the limits.
#[test]
fn items_1_to_3_hold_for_every_seed() {
    let limits: [(&str, f64); 9] = [
        ("internal_wrench_error_final_N", 2.0),
        ("internal_wrench_error_p50_N", 5.0),
        ("tracking_error_pos_final_m", 0.005),
        ("tracking_error_pos_rms_m", 0.015),
        ("tracking_error_vel_final_mps", 0.02),
        ("tracking_error_z_final_m", 0.002),
        ("human_wrench_est_error_final_N", 1.5),
        ("human_wrench_est_error_p90_N", 3.0),
        ("human_wrench_est_error_max_N", 100.0),
    ];
    let run = |seed: u64| {
        let seed_override = format!("seed={seed}");
        let scene = common::run_paper_scene(&[&seed_override]);
        let dir = common::out_dir(&format!("seed_{seed}"));
        let outputs = comanip::record::Outputs::new(&dir, false, false);
        let s =
            comanip::run::run(&scene, &outputs, &comanip::run::RunOptions::default()).expect("run");
        serde_json::to_value(&s).expect("summary as JSON")
    };
    let summaries: Vec<serde_json::Value> = std::thread::scope(|scope| {
        let handles: Vec<_> = (1..=8u64)
            .map(|seed| scope.spawn(move || (seed, run(seed))))
            .collect();
        let mut out: Vec<_> = handles
            .into_iter()
            .map(|h| h.join().expect("seed run"))
            .collect();
        out.sort_by_key(|(seed, _)| *seed);
        out.into_iter().map(|(_, s)| s).collect()
    });
    let mut failures = vec![];
    for (k, s) in summaries.iter().enumerate() {
        let seed = k + 1;
        assert_eq!(s["status"], "completed", "seed {seed}");
        let t_c = s["t_confidence_s"].as_f64().unwrap_or(f64::NAN);
        let row: Vec<String> = limits
            .iter()
            .map(|(key, limit)| {
                let v = s[*key].as_f64().unwrap_or(f64::INFINITY);
                if v > *limit {
                    failures.push(format!("seed {seed}: {key} = {v} > {limit}"));
                }
                format!("{v:.3e}")
            })
            .collect();
        let t_c_in_range = (0.15..=0.30).contains(&t_c);
        if !t_c_in_range {
            failures.push(format!("seed {seed}: t_c = {t_c} s outside [0.15, 0.30]"));
        }
        println!(
            "seed {seed}: t_c {t_c:.3} s ({}); {}",
            if t_c_in_range {
                "in [0.15, 0.30]"
            } else {
                "outside [0.15, 0.30]"
            },
            row.join(" ")
        );
    }
    println!(
        "columns: {}",
        limits.map(|(k, l)| format!("{k} ≤ {l}")).join(", ")
    );
    publish_study(&summaries);
    assert!(failures.is_empty(), "{failures:#?}");
}

/// The study's figures over seeds 1–8 into docs/study.md and the README (their one source).
fn publish_study(summaries: &[serde_json::Value]) {
    use common::figures::{publish, sig3};
    let f = |s: &serde_json::Value, key: &str, scale: f64| sig3(s[key].as_f64().map(|v| v * scale));
    let mut md = String::from(
        "| seed | t_c [s] | ‖h_int‖ last s / median [N] | ‖p_v − p_o‖ last s / RMS [mm] | \
         ‖ṗ_v − ṗ_o‖ [mm/s] | sag [mm] | ĥ_h error last s / p90 / max [N] | π̂_h x, y error |\n\
         |---|---|---|---|---|---|---|---|\n",
    );
    for (k, s) in summaries.iter().enumerate() {
        md.push_str(&format!(
            "| {} | {} | {} / {} | {} / {} | {} | {} | {} / {} / {} | {} |\n",
            k + 1,
            f(s, "t_confidence_s", 1.0),
            f(s, "internal_wrench_error_final_N", 1.0),
            f(s, "internal_wrench_error_p50_N", 1.0),
            f(s, "tracking_error_pos_final_m", 1e3),
            f(s, "tracking_error_pos_rms_m", 1e3),
            f(s, "tracking_error_vel_final_mps", 1e3),
            f(s, "tracking_error_z_final_m", 1e3),
            f(s, "human_wrench_est_error_final_N", 1.0),
            f(s, "human_wrench_est_error_p90_N", 1.0),
            f(s, "human_wrench_est_error_max_N", 1.0),
            f(s, "human_params_rel_error_xy_final", 1.0),
        ));
    }
    md.push_str(
        "| limit | 0.15–0.30 | 2 / 5 | 5 / 15 | 20 | 2 | 1.5 / 3 / 100 | (0.1: not met) |\n",
    );
    let test = "--test adaptive items_1_to_3_hold_for_every_seed";
    publish("docs/study.md", "study-seeds", test, &md);
    // The README's line: the range over the seeds of the headline figures.
    let range = |key: &str, scale: f64| {
        let v: Vec<f64> = summaries
            .iter()
            .filter_map(|s| s[key].as_f64())
            .map(|v| v * scale)
            .collect();
        let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        format!("{}–{}", sig3(Some(lo)), sig3(Some(hi)))
    };
    let readme = format!(
        "| `scenes/paper.toml`, seeds 1–8, 20 s, rapier | measured | the test's limit |\n\
         |---|---|---|\n\
         | ‖h_int − h_int^d‖, last second (Theorem 1: → 0) | {} N | 2 N |\n\
         | ‖p_v − p_o‖ of Σ_h, last second (→ 0) | {} mm | 5 mm |\n\
         | worst ‖^iĥ_h − h_h‖, last second | {} N | 1.5 N |\n\
         | t_c, the leader's confidence time | {} s | 0.15–0.30 s |\n",
        range("internal_wrench_error_final_N", 1.0),
        range("tracking_error_pos_final_m", 1e3),
        range("human_wrench_est_error_final_N", 1.0),
        range("t_confidence_s", 1.0),
    );
    publish("README.md", "readme-study", test, &readme);
}
