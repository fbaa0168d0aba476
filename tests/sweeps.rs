//! The paper's parameter studies (Section 5, Figs. 11–16) on `scenes/paper.toml`, each point a
//! full closed-loop run in rapier (10 s: the soft start, the first stiff stretch and the
//! relaxation after it), run in parallel by `comanip::sweep`. Each asserts the paper's trend
//! over the paper's value set, strictly monotonic between neighbours.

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

/// Prints `what` per point and checks that it strictly increases (`rising`) or decreases
/// along the swept values.
fn check_trend(
    points: &[(f64, Summary)],
    key: &str,
    what: &str,
    get: impl Fn(&Summary) -> f64,
    rising: bool,
) {
    let values: Vec<f64> = points.iter().map(|(_, s)| get(s)).collect();
    let table: Vec<String> = points
        .iter()
        .zip(&values)
        .map(|((p, _), v)| format!("{p}: {v:.4}"))
        .collect();
    println!("{key} → {what}: {}", table.join(", "));
    for w in values.windows(2) {
        assert!(
            if rising { w[1] > w[0] } else { w[1] < w[0] },
            "{what} is not {} along {key}: {table:?}",
            if rising { "rising" } else { "falling" }
        );
    }
}

/// Figs. 11–12: the lower Q_r,p, the closer the object stays to the human's target p_h,d and
/// the smaller the human's force (the person leads); the higher, the more the robots' circle
/// wins and the harder the human pulls.
#[test]
fn lower_robot_weight_lets_the_human_lead() {
    let p = sweep("sweep_q_rp", "gains.q_rp=10,500,2500,10000");
    check_trend(
        &p,
        "Q_r,p",
        "mean ‖p_h − p_h,d‖ [m]",
        |s| s.human_target_distance_mean_m.unwrap(),
        true,
    );
    check_trend(
        &p,
        "Q_r,p",
        "mean ‖f_h‖ [N]",
        |s| s.human_force_mean_N.unwrap(),
        true,
    );
}

/// Fig. 13: the higher R_v, the smaller the robots' effort ‖u‖ (here the stacked joint
/// torques, mean over the run), and the smaller the virtual input ‖u_v‖ that asks for it.
#[test]
fn higher_effort_weight_lowers_the_robots_effort() {
    let p = sweep("sweep_r_v", "gains.r_v=0.1,1,10,100,1000,10000");
    check_trend(
        &p,
        "R_v",
        "mean ‖u‖ = ‖[τ_1; τ_2; τ_3]‖ [N·m, N]",
        |s| s.control_norm_mean,
        false,
    );
    check_trend(
        &p,
        "R_v",
        "mean ‖u_v‖ [N]",
        |s| s.virtual_input_norm_mean.unwrap(),
        false,
    );
}

/// Figs. 15–16: the higher M_v,p, the slower and more damped the motion (smaller virtual
/// accelerations, a slower object) and the smaller the robots' effort ‖u‖.
#[test]
fn heavier_virtual_object_moves_slower_with_less_effort() {
    let p = sweep("sweep_m_vp", "gains.m_vp=2,5,10,50,500");
    check_trend(
        &p,
        "M_v,p",
        "mean ‖p̈_v‖ [m/s²]",
        |s| s.virtual_acceleration_mean_mps2.unwrap(),
        false,
    );
    check_trend(
        &p,
        "M_v,p",
        "mean ‖u‖ = ‖[τ_1; τ_2; τ_3]‖ [N·m, N]",
        |s| s.control_norm_mean,
        false,
    );
    // The speed falls over the set (not between every pair: 2 → 5 kg differ by under 2 %).
    let speed: Vec<f64> = p
        .iter()
        .map(|(_, s)| s.object_speed_mean_mps.unwrap())
        .collect();
    println!("M_v,p → mean ‖ṗ_h‖ [m/s]: {speed:.4?}");
    assert!(speed[4] < 0.5 * speed[0] && speed[3] < speed[0]);
}
