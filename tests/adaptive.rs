//! The adaptive law (41)–(47), first version, in the rapier closed loop with x_v = x_r,d
//! (`team.leader_layer = "reference"`): it holds the team and tracks the paper's circle.
//! (The full shared-control loop with this law is not stable yet: see the README.)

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
/// on the analytic engine — the confidence index rises at the paper's time, the estimates stay
/// accurate, the followers track x_v, the object follows x_v, the circle shrinks while the
/// human is stiff (Fig. 8).
#[test]
fn the_papers_study_closes_on_both_engines() {
    for engine in ["rapier", "analytic"] {
        study(engine);
    }
}

fn study(engine: &str) {
    let o = vec![
        "record.rrd=false".to_string(),
        format!("physics.engine=\"{engine}\""),
    ];
    let scene = comanip::scene::Scene::load(&common::repo().join("scenes/paper.toml"), &o).unwrap();
    let dir = common::out_dir(&format!("study_{engine}"));
    let outputs = comanip::record::Outputs::new(&dir, false, true);
    let s = comanip::run::run(&scene, &outputs, &comanip::run::RunOptions::default()).unwrap();
    let m = common::Metrics::read(outputs.metrics.as_ref().unwrap());
    let (t, x, y) = (
        m.time(),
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
    let sat: u64 = s.saturation_ticks.iter().sum();
    println!(
        "{engine}: t_c {:?} s (paper ≈ 0.22); ĥ_h error final {:.2?} N, ĥ_int {:.2?}; followers {:.4?} m; ‖p_v − p_o‖ rms {:.3?} m, final {:.3?} m; \
         radius {soft:.2} m soft vs {stiff:.2} m stiff; saturated {sat} of {} robot-ticks",
        s.t_confidence_s,
        s.human_wrench_est_error_final_N,
        s.internal_wrench_est_error_final_N,
        s.trajectory_est_pose_error_final,
        s.tracking_error_pos_rms_m,
        s.tracking_error_pos_final_m,
        3 * s.ticks
    );
    assert_eq!(s.status, "completed");
    assert!(s.t_confidence_s.is_some_and(|t| (0.15..=0.4).contains(&t)));
    assert!(s.human_wrench_est_error_final_N.unwrap() < 10.0);
    assert!(s.trajectory_est_pose_error_final.unwrap() < 0.05);
    assert!(s.tracking_error_pos_rms_m.unwrap() < 0.2);
    assert!(stiff < 0.8 * soft);
    assert!(
        sat < 3 * s.ticks / 20,
        "saturation in under 5 % of the robot-ticks"
    );
}
