//! The paper's parameter studies (Section 5, Figs. 11–16) on `scenes/paper.toml`, each point a
//! full closed-loop run in rapier (10 s: the soft start, the first stiff stretch and the
//! relaxation after it), run in parallel by `comanip::sweep`. Each asserts the paper's trend
//! over the paper's value set: monotonic between neighbours (allowed to go the wrong way by
//! under 2 % where neighbouring values barely change the motion, e.g. R_v = 0.1 and 1, or
//! M_v,p = 5 and 10 kg) and a stated overall change; each publishes what it measured into
//! docs/study.md (`common::figures`).

mod common;

use comanip::run::Summary;
use comanip::sweep::{GridAxis, run_sweep};

/// Runs the paper scene over `grid` ("key=v1,v2,…"); returns (value, summary) in grid order.
fn sweep(name: &str, grid: &str) -> Vec<(f64, Summary)> {
    let dir = common::out_dir(name);
    let set = [
        "duration_s=10.0".to_string(),
        "record.rrd=false".to_string(),
        "record.metrics=false".to_string(),
    ];
    let axis = GridAxis::parse(grid).unwrap();
    let results = run_sweep(
        &common::repo().join("scenes/paper.toml"),
        &[axis],
        &set,
        &dir,
    )
    .expect("the sweep runs");
    results
        .into_iter()
        .map(|(point, s)| {
            assert_eq!(s.status, "completed", "{point:?}: {:?}", s.error);
            let value = point[0].split('=').nth(1).unwrap().parse().unwrap();
            (value, s)
        })
        .collect()
}

/// Prints `what` per point and checks its trend along the swept values: every step goes the
/// paper's way (`rising` or falling) or, where neighbouring points barely differ, the wrong
/// way by less than `tolerance` (relative); and over the whole set it changes by at least the
/// factor `overall` (last/first ≥ `overall` rising, ≤ 1/`overall` falling).
fn check_trend(
    points: &[(f64, Summary)],
    key: &str,
    what: &str,
    get: impl Fn(&Summary) -> f64,
    rising: bool,
    tolerance: f64,
    overall: f64,
) -> String {
    let values: Vec<f64> = points.iter().map(|(_, s)| get(s)).collect();
    let table: Vec<String> = points
        .iter()
        .zip(&values)
        .map(|((p, _), v)| format!("{p}: {v:.4}"))
        .collect();
    println!(
        "{key} → {what}: {} (steps within {:.0} %, overall ×{overall} asked)",
        table.join(", "),
        tolerance * 100.0
    );
    let dir = if rising { "rising" } else { "falling" };
    for w in values.windows(2) {
        let (a, b) = if rising { (w[0], w[1]) } else { (w[1], w[0]) };
        assert!(
            b > a * (1.0 - tolerance),
            "{what} is not {dir} along {key}: {table:?}"
        );
    }
    let (first, last) = (values[0], values[values.len() - 1]);
    let change = if rising { last / first } else { first / last };
    assert!(
        change >= overall,
        "{what} changes by ×{change:.2} only along {key}: {table:?}"
    );
    let cells: Vec<String> = values
        .iter()
        .map(|v| common::figures::sig3(Some(*v)))
        .collect();
    format!("| {what} | {} |", cells.join(" | "))
}

/// The sweep's measured trends as docs/study.md's block `name`: one column per swept value.
fn publish_sweep(name: &str, test: &str, key: &str, points: &[(f64, Summary)], rows: &[String]) {
    let values: Vec<String> = points.iter().map(|(v, _)| format!("{key} = {v}")).collect();
    let md = format!(
        "| mean over 10 s | {} |\n|---|{}\n{}\n",
        values.join(" | "),
        "---|".repeat(values.len()),
        rows.join("\n")
    );
    common::figures::publish("docs/study.md", name, &format!("--test sweeps {test}"), &md);
}

/// Figs. 11–12: the lower Q_r,p, the closer the object stays to the human's target p_h,d and
/// the smaller the human's force (the person leads); the higher, the more the robots' circle
/// wins and the harder the human pulls.
#[test]
fn lower_robot_weight_lets_the_human_lead() {
    let p = sweep("sweep_q_rp", "gains.q_rp=10,500,2500,10000");
    let rows = [
        check_trend(
            &p,
            "Q_r,p",
            "‖p_h − p_h,d‖ [m]",
            |s| s.human_target_distance_mean_m.unwrap(),
            true,
            0.0,
            2.0,
        ),
        check_trend(
            &p,
            "Q_r,p",
            "‖f_h‖ [N]",
            |s| s.human_force_mean_N.unwrap(),
            true,
            0.0,
            4.0,
        ),
    ];
    publish_sweep(
        "sweep-q_rp",
        "lower_robot_weight_lets_the_human_lead",
        "Q_r,p",
        &p,
        &rows,
    );
}

/// Fig. 13: the higher R_v, the smaller the robots' effort ‖u‖ (here the stacked joint
/// torques, mean over the run), and the smaller the virtual input ‖u_v‖ that asks for it.
#[test]
fn higher_effort_weight_lowers_the_robots_effort() {
    let p = sweep("sweep_r_v", "gains.r_v=0.1,1,10,100,1000,10000");
    let rows = [
        check_trend(
            &p,
            "R_v",
            "‖u‖ = ‖[τ_1; τ_2; τ_3]‖ [N·m, N]",
            |s| s.control_norm_mean,
            false,
            0.02,
            1.6,
        ),
        check_trend(
            &p,
            "R_v",
            "‖u_v‖ [N]",
            |s| s.virtual_input_norm_mean.unwrap(),
            false,
            0.02,
            3.0,
        ),
    ];
    publish_sweep(
        "sweep-r_v",
        "higher_effort_weight_lowers_the_robots_effort",
        "R_v",
        &p,
        &rows,
    );
}

/// Figs. 15–16: the higher M_v,p, the slower and more damped the motion (smaller virtual
/// accelerations, a slower object) and the smaller the robots' effort ‖u‖.
#[test]
fn heavier_virtual_object_moves_slower_with_less_effort() {
    let p = sweep("sweep_m_vp", "gains.m_vp=2,5,10,50,500");
    let mut rows = vec![
        check_trend(
            &p,
            "M_v,p",
            "‖p̈_v‖ [m/s²]",
            |s| s.virtual_acceleration_mean_mps2.unwrap(),
            false,
            0.02,
            3.0,
        ),
        check_trend(
            &p,
            "M_v,p",
            "‖u‖ = ‖[τ_1; τ_2; τ_3]‖ [N·m, N]",
            |s| s.control_norm_mean,
            false,
            0.02,
            1.6,
        ),
    ];
    // The speed falls over the set (not between every pair: neighbours may barely differ).
    let speed: Vec<f64> = p
        .iter()
        .map(|(_, s)| s.object_speed_mean_mps.unwrap())
        .collect();
    println!("M_v,p → mean ‖ṗ_h‖ [m/s]: {speed:.4?}");
    assert!(speed[4] < 0.5 * speed[0] && speed[3] < speed[0]);
    let cells: Vec<String> = speed
        .iter()
        .map(|v| common::figures::sig3(Some(*v)))
        .collect();
    rows.push(format!("| ‖ṗ_h‖ [m/s] | {} |", cells.join(" | ")));
    publish_sweep(
        "sweep-m_vp",
        "heavier_virtual_object_moves_slower_with_less_effort",
        "M_v,p",
        &p,
        &rows,
    );
}

/// The sweep table (`sweep.csv`): one column per key, `status` and `error` once each and the
/// error in its own column, and the same cells whether the summaries come as values or
/// through their JSON text (as from a Ray worker: every f64 read back exactly).
#[test]
fn sweep_table_has_each_column_once_and_survives_json() {
    use comanip::sweep::table;
    let run = |o: &[&str]| {
        let (s, _) = common::run_paper("sweep_table", o);
        serde_json::to_value(&s).unwrap()
    };
    let ok = run(&["duration_s=0.2", "record.metrics=false"]);
    let bad = run(&[
        "duration_s=0.2",
        "record.metrics=false",
        "human.stiffness.x=[[0.0,1e9]]",
    ]);
    let keys = vec!["human.stiffness.x".to_string()];
    let points = |a: &serde_json::Value, b: &serde_json::Value| {
        vec![
            (vec!["human.stiffness.x=50".to_string()], a.clone()),
            (vec!["human.stiffness.x=1e9".to_string()], b.clone()),
        ]
    };
    let t = table(&keys, &points(&ok, &bad));
    let header = &t[0];
    let mut unique = header.clone();
    unique.sort();
    unique.dedup();
    println!("{} columns: {:?} …", header.len(), &header[..6]);
    assert_eq!(unique.len(), header.len(), "a column twice in {header:?}");
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    assert_eq!(t[2][col("status")], "failed");
    assert!(
        t[2][col("error")].contains("diverged"),
        "{:?}",
        t[2][col("error")]
    );
    assert_eq!(t[1][col("error")], "");
    let through_json = |v: &serde_json::Value| -> serde_json::Value {
        serde_json::from_str(&serde_json::to_string(v).unwrap()).unwrap()
    };
    assert_eq!(
        table(&keys, &points(&through_json(&ok), &through_json(&bad))),
        t
    );
}
