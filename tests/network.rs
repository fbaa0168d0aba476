//! Any team on any graph (issue 27): a fast matrix of short runs of the paper's scene over
//! team sizes and graph families with the gains derived from each network, and the derived
//! gains themselves as `comanip check` prints them. The full 20 s matrix is
//! `comanip matrix scenes/paper.toml` (docs/method.md, "What follows the network").

mod common;

use comanip::matrix::{Criteria, Family, run_matrix};
use comanip::scene::Scene;

fn paper() -> std::path::PathBuf {
    common::repo().join("scenes/paper.toml")
}

/// The paper's scene for 20 s (recording off) over every family at sizes 2–12, seed 1, with
/// the gains derived from each network: every cell completes and meets the figures
/// over the last second (‖h_int − h_int^d‖ ≤ 2·√(N/3) N, tracking ≤ 5 mm, ĥ_h ≤ 1.5 N,
/// t_c ≤ 0.5 s). Before the tree sum of ĥ_h (`gains.human_wrench_sum`), lines and random
/// trees of 8–12 missed t_c, and the line of 12 every figure but tracking.
#[test]
fn every_family_and_size_meets_the_figures() {
    let out = common::out_dir("network_matrix");
    let families = [
        Family::Line,
        Family::Ring,
        Family::Star,
        Family::Complete,
        Family::Tree,
        Family::Random,
    ];
    let cases = comanip::matrix::cases(&[2, 3, 4, 5, 6, 8, 10, 12], &families, &[1]);
    let set = [
        "record.rrd=false".to_owned(),
        "record.metrics=false".to_owned(),
    ];
    let criteria = Criteria::default();
    let outcomes = run_matrix(&paper(), &cases, &set, &out, &criteria).expect("runs");
    let mut failures = vec![];
    for o in &outcomes {
        let s = &o.summary;
        println!(
            "{} N = {}: {} h_int {:.2} N (limit {:.2}), tracking {:.2} mm, ĥ_h {:.2} N, t_c {:.3} s, \
             separation {:.1e} m; misses {:?}",
            o.case.family,
            o.case.n,
            s.status,
            s.internal_wrench_error_final_N.unwrap_or(f64::NAN),
            criteria.internal_wrench_limit(o.case.n),
            s.tracking_error_pos_final_m.unwrap_or(f64::NAN) * 1e3,
            s.human_wrench_est_error_final_N.unwrap_or(f64::NAN),
            s.t_confidence_s.unwrap_or(f64::NAN),
            s.max_grasp_separation_m,
            o.missed,
        );
        if !(s.status == "completed" && o.missed.is_empty()) {
            failures.push(format!("{} N = {}", o.case.family, o.case.n));
        }
    }
    assert!(failures.is_empty(), "missed: {failures:?}");
    for f in ["matrix.csv", "matrix.md", "matrix.png"] {
        assert!(out.join(f).is_file(), "{f} written");
    }
    publish_teams(&outcomes, &criteria);
}

/// The matrix's figures into docs/teams.md (one row per family and size) and its summary into
/// the README: their one source.
fn publish_teams(outcomes: &[comanip::matrix::Outcome], criteria: &Criteria) {
    use common::figures::{publish, sig3};
    let mut md = String::from(
        "| graph | N | ‖h_int‖ [N] (limit) | ‖p_v − p_o‖ [mm] | ĥ_h error [N] | t_c [s] | grasp separation [m] |\n\
         |---|---|---|---|---|---|---|\n",
    );
    let mut worst_ratio: f64 = 0.0;
    for o in outcomes {
        let s = &o.summary;
        let limit = criteria.internal_wrench_limit(o.case.n);
        worst_ratio = worst_ratio.max(s.internal_wrench_error_final_N.unwrap_or(f64::NAN) / limit);
        md.push_str(&format!(
            "| {} | {} | {} ({}) | {} | {} | {} | {} |\n",
            o.case.family,
            o.case.n,
            sig3(s.internal_wrench_error_final_N),
            sig3(Some(limit)),
            sig3(s.tracking_error_pos_final_m.map(|v| v * 1e3)),
            sig3(s.human_wrench_est_error_final_N),
            sig3(s.t_confidence_s),
            sig3(Some(s.max_grasp_separation_m)),
        ));
    }
    let test = "--test network every_family_and_size_meets_the_figures";
    publish("docs/teams.md", "teams", test, &md);
    let worst = |get: &dyn Fn(&comanip::run::Summary) -> Option<f64>| {
        sig3(
            outcomes
                .iter()
                .filter_map(|o| get(&o.summary))
                .reduce(f64::max),
        )
    };
    let readme = format!(
        "| {} teams (N = 2–12; line, ring, star, complete, random tree and graph), 20 s, rapier | worst | limit |\n\
         |---|---|---|\n\
         | ‖h_int − h_int^d‖ over its limit 2·√(N/3) N | {} | 1 |\n\
         | ‖p_v − p_o‖ of Σ_h | {} mm | 5 mm |\n\
         | worst ‖^iĥ_h − h_h‖ | {} N | 1.5 N |\n\
         | t_c | {} s | 0.5 s |\n",
        outcomes.len(),
        sig3(Some(worst_ratio)),
        worst(&|s| s.tracking_error_pos_final_m.map(|v| v * 1e3)),
        worst(&|s| s.human_wrench_est_error_final_N),
        worst(&|s| s.t_confidence_s),
    );
    publish("README.md", "readme-teams", test, &readme);
}

/// One to five ticks of delay on every link, the line of 3 and the ring of 6 (issue 27,
/// item 3), 20 s: every run completes with h_int ≤ 4 N, tracking ≤ 5 mm and ĥ_h ≤ 3 N over
/// the last second.
#[test]
fn delays_of_one_to_five_ticks_meet_the_figures() {
    let mut failures = vec![];
    let runs: Vec<(usize, &str, usize)> = (1..=5)
        .flat_map(|d| [(3, "line", d), (6, "ring", d)])
        .collect();
    let out = common::out_dir("network_delays");
    let summaries: Vec<_> = std::thread::scope(|scope| {
        let handles: Vec<_> = runs
            .chunks(runs.len().div_ceil(2))
            .map(|chunk| {
                let out = out.clone();
                scope.spawn(move || {
                    chunk
                        .iter()
                        .map(|&(n, t, d)| {
                            let set: Vec<String> = [
                                format!("team.n={n}"),
                                format!("graph.topology={t}"),
                                format!("graph.delay_ticks={d}"),
                                "record.rrd=false".into(),
                                "record.metrics=false".into(),
                            ]
                            .into();
                            let scene = Scene::load(&paper(), &set).expect("scene");
                            let dir = out.join(format!("{t}{n}-delay{d}"));
                            std::fs::create_dir_all(&dir).expect("output folder");
                            let outputs = comanip::record::Outputs::new(&dir, false, false);
                            let s = comanip::run::run(
                                &scene,
                                &outputs,
                                &comanip::run::RunOptions::default(),
                            )
                            .expect("run");
                            ((n, t, d), s)
                        })
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().unwrap())
            .collect()
    });
    for ((n, t, d), s) in &summaries {
        let (h, trk, hh) = (
            s.internal_wrench_error_final_N.unwrap_or(f64::NAN),
            s.tracking_error_pos_final_m.unwrap_or(f64::NAN),
            s.human_wrench_est_error_final_N.unwrap_or(f64::NAN),
        );
        println!(
            "{t} of {n}, {d} tick(s) of delay: {} h_int {h:.2} N (limit 4), tracking {:.2} mm \
             (limit 5), ĥ_h {hh:.2} N (limit 3), t_c {:?}",
            s.status,
            trk * 1e3,
            s.t_confidence_s
        );
        if !(s.status == "completed" && h <= 4.0 && trk <= 5e-3 && hh <= 3.0) {
            failures.push(format!("{t} {n} delay {d}"));
        }
    }
    assert!(failures.is_empty(), "{failures:?}");
    use common::figures::sig3;
    let mut md = String::from(
        "| graph | delay [ticks] | ‖h_int‖ [N] | ‖p_v − p_o‖ [mm] | ĥ_h error [N] | t_c [s] |\n\
         |---|---|---|---|---|---|\n",
    );
    let mut rows = summaries.clone();
    rows.sort_by_key(|((n, _, d), _)| (*n, *d));
    for ((n, t, d), s) in &rows {
        md.push_str(&format!(
            "| {t} of {n} | {d} | {} | {} | {} | {} |\n",
            sig3(s.internal_wrench_error_final_N),
            sig3(s.tracking_error_pos_final_m.map(|v| v * 1e3)),
            sig3(s.human_wrench_est_error_final_N),
            sig3(s.t_confidence_s),
        ));
    }
    md.push_str("| limit | | 4 | 5 | 3 | |\n");
    common::figures::publish(
        "docs/teams.md",
        "network-delays",
        "--test network delays_of_one_to_five_ticks_meet_the_figures",
        &md,
    );
}

/// The derived gains follow the graph, and a scene key still wins: the paper's line of 3
/// gets the paper's γ, settle time and low-pass; a line of 8 a larger γ and slower ones; an
/// explicit `gains.gamma` is kept and reported as the scene's.
#[test]
fn the_scene_gets_the_derived_gains_unless_it_sets_them() {
    let load = |set: &[&str]| {
        Scene::load(
            &paper(),
            &set.iter().map(|s| s.to_string()).collect::<Vec<_>>(),
        )
        .expect("scene")
    };
    let three = load(&[]);
    let g = &three.gains;
    println!("{}", three.network_report().unwrap());
    assert_eq!(
        (g.wrench.gamma, g.wrench.consensus_layer),
        (300.0, 4.0),
        "the line of 3"
    );
    assert_eq!(
        (g.leader.observer_settle_s, g.leader.admittance_filter_s),
        (0.05, 0.2)
    );
    let eight = load(&["team.n=8"]);
    println!("{}", eight.network_report().unwrap());
    assert!(eight.gains.wrench.gamma > 300.0 && eight.gains.leader.observer_settle_s > 0.05);
    let given = load(&["team.n=8", "gains.gamma=500"]);
    let report = given.network_report().unwrap();
    println!("{report}");
    assert_eq!(given.gains.wrench.gamma, 500.0);
    assert!(report.contains("gains.gamma = 500 (the scene's; derived: 3200)"));
    // `check` names the engine and its step: rapier's sweeps follow the team size.
    assert!(
        three.engine_report().contains("rapier")
            && three
                .engine_report()
                .contains("grasp rows by forward sweeps")
    );
    assert!(
        eight
            .engine_report()
            .contains("grasp rows by the exact solve")
    );
    let analytic = load(&["physics.engine=analytic"]);
    println!("{}", analytic.engine_report());
    assert!(analytic.engine_report().starts_with("engine: analytic"));
    // The relay's horizon of the belief is the report's: the leader's eccentricity × age.
    let delayed = load(&["team.n=8", "graph.delay_ticks=2"]);
    assert!(
        delayed
            .network_report()
            .unwrap()
            .contains("relay horizon 21 ticks")
    );
}

/// (39)'s conditions bind only where (39) runs: the line of 24 that the relay runs is
/// accepted; with `follower_observer = "finite_time"` it is refused naming the key.
#[test]
fn the_followers_observer_is_checked_only_where_it_runs() {
    let load = |extra: &[&str]| {
        let mut set = vec!["team.n=24".to_owned(), "physics.engine=analytic".to_owned()];
        set.extend(extra.iter().map(|s| s.to_string()));
        Scene::load(&paper(), &set).expect("scene")
    };
    let relay = load(&[]);
    comanip::setup::graph(&relay, relay.leader()).expect("the relay has no (39) condition");
    let observer = load(&["gains.follower_observer=\"finite_time\""]);
    let err = comanip::setup::graph(&observer, observer.leader()).unwrap_err();
    println!("{err}");
    assert_eq!(err.key, "gains.mu1");
}
