//! End-to-end runs of the simulator core: the paper scene held still for its full duration,
//! the Newton–Euler balance of the grasp wrenches, determinism, the `.rrd` read back by the
//! Rerun SDK, and failures that still leave a readable recording.

mod common;

use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use comanip::math::Vec3;
use comanip::record::Outputs;
use comanip::run::{RunOptions, run};
use comanip::world::World;

fn rerun_verify(path: &std::path::Path) {
    // `python -m rerun` of the provisioned environment: the pinned CLI, whatever is on PATH.
    let out = Command::new(common::rerun_python())
        .args(["-m", "rerun", "rrd", "verify"])
        .arg(path)
        .output()
        .expect("the provisioned Python runs");
    let text =
        String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    println!(
        "rerun rrd verify {}: {}",
        path.display(),
        text.lines().last().unwrap_or("")
    );
    assert!(out.status.success(), "rerun rrd verify failed: {text}");
}

#[test]
fn hold_scene_holds_still_for_20_s_and_its_recording_reads_back() {
    let scene = common::hold_scene(&[]);
    let dir = common::out_dir("paper_hold");
    let outputs = Outputs::new(&dir, true, true);
    let s = run(&scene, &outputs, &RunOptions::default()).expect("run");
    println!(
        "status {}, {} ticks, {:.3} s; object moved {:.3e} m (limit 1e-2); grasp separation {:.3e} m (limit 1e-4), rotation {:.3e} rad; RTF {:.1}",
        s.status,
        s.ticks,
        s.sim_time_s,
        s.max_object_displacement_m,
        s.max_grasp_separation_m,
        s.max_grasp_rotation_rad,
        s.real_time_factor
    );
    assert_eq!(s.status, "completed");
    assert_eq!(s.ticks, 20_000);
    assert!(s.max_object_displacement_m < 1e-2);
    assert!(s.max_grasp_separation_m < 1e-4);
    // The three files, and the summary keys the issue names.
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(outputs.summary.as_ref().unwrap()).unwrap())
            .unwrap();
    for key in [
        "ticks",
        "sim_time_s",
        "wall_time_s",
        "real_time_factor",
        "max_grasp_separation_m",
        "max_grasp_rotation_rad",
        "robots",
        "scene",
        "seed",
    ] {
        assert!(summary.get(key).is_some(), "summary.json lacks {key}");
    }
    let rrd = outputs.rrd.as_ref().unwrap();
    let mb = std::fs::metadata(rrd).unwrap().len() as f64 / 1e6;
    println!("run.rrd: {mb:.1} MB (limit 50 MB)");
    assert!(mb < 50.0);
    rerun_verify(rrd);
    // The Rerun SDK's reader finds exactly the values metrics.csv holds.
    let out = Command::new(common::rerun_python())
        .arg(common::repo().join("tests/read_rrd.py"))
        .arg(&dir)
        .args([
            "plots/object/position/z",
            "plots/robot_2/grasp_wrench/fz",
            "plots/human/force/x",
        ])
        .output()
        .expect("python3 runs");
    println!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        out.status.success(),
        "the .rrd series differ from metrics.csv"
    );
}

/// Steps the hold team for `ticks` ticks, calling `each` after every step.
fn hold_run(overrides: &[&str], ticks: usize, mut each: impl FnMut(usize, &World)) {
    common::drive(overrides, ticks, |tick, w, _, _, stepped| {
        if stepped {
            each(tick, w)
        }
    });
}

/// Σ f_i + f_h + m g (world) after the last step [N].
fn force_balance(world: &World) -> Vec3 {
    let t = world.state();
    let team = &world.model().team;
    t.grasp_wrenches
        .iter()
        .map(|h| h.fixed_rows::<3>(0).into_owned())
        .sum::<Vec3>()
        + t.human_wrench.fixed_rows::<3>(0)
        + team.object.mass_kg * team.gravity
}

/// At rest the measured grasp forces plus the human force balance the object's weight.
#[test]
fn at_rest_grasp_forces_and_human_force_balance_the_weight() {
    for n in [2usize, 3, 6] {
        let n_s = format!("team.n={n}");
        let mut worst: f64 = 0.0;
        let mut fz: f64 = 0.0;
        let mut first: f64 = 0.0;
        // Exact object models: with the default 3 % error each robot carries a slightly wrong
        // share, the team creeps, and the object is not at rest.
        hold_run(&[&n_s, "team.object_model_error=0.0"], 1000, |tick, w| {
            // The first ticks settle the PGS warm start; "at rest" is the second half-second.
            if tick < 500 {
                first = first.max(force_balance(w).norm());
                return;
            }
            worst = worst.max(force_balance(w).norm());
            fz = w.state().grasp_wrenches.iter().map(|h| h[2]).sum();
        });
        println!(
            "N = {n}: |Σ f_i + f_h + m g| ≤ {worst:.2e} N over [0.5, 1] s (limit 1e-6; {first:.1e} N before); Σ f_z = {fz:.9} N (weight 49.05 N)"
        );
        assert!(worst < 1e-6);
    }
}

/// With the human pushing the team moves slightly; over every step Newton–Euler on the object,
/// from the measured grasp wrenches, closes with rapier's own velocity change.
#[test]
fn newton_euler_on_the_object_closes_while_the_human_pushes() {
    for n in [2usize, 3, 6] {
        let n_s = format!("team.n={n}");
        let mut worst = (0.0f64, 0.0f64);
        let mut push: f64 = 0.0;
        hold_run(
            &[&n_s, "human.desired_position_m=[0.3,-0.2,1.0]"],
            2000,
            |_, w| {
                let r = w.truth().newton_residual;
                worst.0 = worst.0.max(r.fixed_rows::<3>(0).norm());
                worst.1 = worst.1.max(r.fixed_rows::<3>(3).norm());
                push = push.max(w.state().human_wrench.fixed_rows::<3>(0).norm());
            },
        );
        println!(
            "N = {n}: human force up to {push:.1} N; Newton–Euler residual ≤ {:.2e} N, {:.2e} N·m (limit 1e-6)",
            worst.0, worst.1
        );
        assert!(push > 10.0);
        assert!(worst.0 < 1e-6 && worst.1 < 1e-6);
    }
}

/// summary.json and metrics.csv come from the same per-tick signals: the summary's figures,
/// recomputed from the recorded columns, are the summary's (exact for maxima; 1e-12 relative
/// where the columns hold per-robot norms the summary stacks, ‖·‖² against the squared norm).
#[test]
fn the_summary_reduces_the_recorded_signals() {
    let (s, m, dir) = common::run_scene_kept(
        common::run_paper_scene(&["duration_s=3.0"]),
        "summary_from_columns",
    );
    let n = s.robots;
    let col = |r: usize, what: &str| m.column(&format!("plots/robot_{r}/{what}"));
    let per_robot = |what: &str| (1..=n).map(|r| col(r, what)).collect::<Vec<_>>();
    let max_of = |cols: &[Vec<f64>]| cols.iter().flatten().copied().fold(0.0, f64::max);
    let rows = m.rows.len();
    let last = rows - 1000;
    // Worst robot's mean over the last second.
    let final_worst = |cols: &[Vec<f64>]| {
        cols.iter()
            .map(|c| c[last..].iter().sum::<f64>() / 1000.0)
            .fold(0.0, f64::max)
    };
    let stacked =
        |cols: &[Vec<f64>], k: usize| cols.iter().map(|c| c[k] * c[k]).sum::<f64>().sqrt();
    let torque = per_robot("torque_norm");
    let h_int = per_robot("internal_wrench_N");
    // The tracking error the figures draw (Fig. 10, baselines.png), from metrics.csv.
    let table = comanip::record::report::Table::read(&dir.join("metrics.csv")).unwrap();
    let tracking = comanip::record::report::tracking_error(&table).unwrap();
    let tracking_final = tracking[last..].iter().sum::<f64>() / 1000.0;
    let tracking_rms = (tracking.iter().map(|e| e * e).sum::<f64>() / rows as f64).sqrt();
    let h_int_final = (last..rows).map(|k| stacked(&h_int, k)).sum::<f64>() / 1000.0;
    let control_mean = (0..rows).map(|k| stacked(&torque, k)).sum::<f64>() / rows as f64;
    let checks = [
        (
            "max_grasp_separation_m",
            s.max_grasp_separation_m,
            max_of(&per_robot("grasp_separation_m")),
            0.0,
        ),
        (
            "max_grasp_rotation_rad",
            s.max_grasp_rotation_rad,
            max_of(&per_robot("grasp_rotation_rad")),
            0.0,
        ),
        (
            "max_object_displacement_m",
            s.max_object_displacement_m,
            max_of(&[m.column("plots/object/displacement_m")]),
            0.0,
        ),
        (
            "max_newton_residual_force_N",
            s.max_newton_residual_force_N,
            max_of(&[m.column("plots/newton/residual_force_N")]),
            0.0,
        ),
        ("control_norm_max", s.control_norm_max, max_of(&torque), 0.0),
        (
            "control_norm_mean",
            s.control_norm_mean,
            control_mean,
            1e-12,
        ),
        (
            "human_wrench_est_error_final_N",
            s.human_wrench_est_error_final_N.unwrap(),
            final_worst(&per_robot("human_wrench_est_error_N")),
            1e-12,
        ),
        (
            "internal_wrench_est_error_final_N",
            s.internal_wrench_est_error_final_N.unwrap(),
            final_worst(&per_robot("internal_wrench_est_error_N")),
            1e-12,
        ),
        (
            "internal_wrench_error_final_N",
            s.internal_wrench_error_final_N.unwrap(),
            h_int_final,
            1e-12,
        ),
        (
            "tracking_error_pos_final_m",
            s.tracking_error_pos_final_m.unwrap(),
            tracking_final,
            1e-12,
        ),
        // (the summary sums the squares in its own order: 1.3e-11 apart here)
        (
            "tracking_error_pos_rms_m",
            s.tracking_error_pos_rms_m.unwrap(),
            tracking_rms,
            1e-10,
        ),
    ];
    for (key, summary, columns, rel) in checks {
        println!(
            "{key}: summary {summary:e}, from metrics.csv {columns:e} (relative tolerance {rel:e})"
        );
        assert!(
            summary > 0.0,
            "{key} must be loaded for the comparison to mean something"
        );
        assert!((summary - columns).abs() <= rel * summary.abs(), "{key}");
    }
    common::discard(&dir);
}

#[test]
fn same_scene_and_seed_give_identical_metrics() {
    let scene = common::hold_scene(&[
        "duration_s=2.0",
        "graph.loss_probability=0.1",
        "record.rrd=false",
    ]);
    let read = |name: &str| {
        let dir = common::out_dir(name);
        let outputs = Outputs::new(&dir, false, true);
        run(&scene, &outputs, &RunOptions::default()).unwrap();
        std::fs::read(outputs.metrics.unwrap()).unwrap()
    };
    let a = read("determinism_a");
    let b = read("determinism_b");
    println!("metrics.csv: {} bytes and {} bytes", a.len(), b.len());
    assert!(!a.is_empty());
    assert!(a == b, "two runs of the same scene and seed differ");
}

#[test]
fn a_run_that_goes_non_finite_stops_naming_tick_and_quantity_and_leaves_a_readable_rrd() {
    // An absurdly stiff human spring (k dt²/m ≫ 1) makes the explicit 1 kHz coupling diverge.
    let scene = common::hold_scene(&[
        "duration_s=2.0",
        "human.stiffness.x=[[0.0,1e15]]",
        "human.desired_position_m=[0.01,0.0,0.94]",
    ]);
    let dir = common::out_dir("non_finite");
    let outputs = Outputs::new(&dir, true, true);
    let s = run(&scene, &outputs, &RunOptions::default()).unwrap();
    println!("status {}: {:?} after {} ticks", s.status, s.error, s.ticks);
    assert_eq!(s.status, "failed");
    let e = s.error.unwrap();
    // Caught at the first tick at which a grasp opens past 1 cm (before anything is NaN).
    assert!(
        (e.contains("non-finite") || e.contains("diverged")) && e.contains("tick"),
        "{e}"
    );
    assert!(s.ticks < 2000);
    rerun_verify(outputs.rrd.as_ref().unwrap());
}

/// Regression (issue 11): 12 robots on a complete graph went numerically wrong within 0.1 s
/// (NaN torques from t = 0.078 s, grasps 1e114 m apart) and the run still said `completed`.
#[test]
fn a_diverging_run_never_reports_success() {
    // rapier's forward sweeps cannot hold twelve robots on the 5 kg object (docs/limits.md).
    let scene = common::run_paper_scene(&[
        "duration_s=0.5",
        "team.n=12",
        "graph.topology=complete",
        "physics.joint_sweeps=forward",
    ]);
    let dir = common::out_dir("diverging_team");
    let outputs = Outputs::new(&dir, false, true);
    let s = run(&scene, &outputs, &RunOptions::default()).unwrap();
    println!("status {}: {:?} after {} ticks", s.status, s.error, s.ticks);
    assert_eq!(s.status, "failed");
    let e = s.error.unwrap();
    assert!(e.contains("tick") && e.contains("robot"), "{e}");
    assert!(s.ticks < 500);
    assert!(s.max_grasp_separation_m.is_finite());
    // A human spring of 1e9 N/m (k dt²/m ≫ 1) diverges the same way.
    let scene = common::run_paper_scene(&["duration_s=0.5", "human.stiffness.x=[[0.0,1e9]]"]);
    let s = run(&scene, &outputs, &RunOptions::default()).unwrap();
    println!("stiff human: {}: {:?}", s.status, s.error);
    assert_eq!(s.status, "failed");
}

/// Issue 28: twelve robots of 410 kg hold the paper's 5 kg object under the hold law. With
/// rapier's forward Gauss–Seidel sweeps a grasp opens past 1 cm within 0.1 s (the error grows
/// about 15 % per tick, docs/limits.md). Symmetric sweeps hold it to ~1e-6 m; the exact solve
/// of the grasp star (rapier patch `rapier3d-f64-star-solve.diff`, which `auto` picks from 8
/// robots) holds it to rounding. The limit, 1e-5 m, is issue 28's; the exact solve's is
/// 1e-12 m, for a velocity constraint met exactly each step leaves only the step's
/// second-order position error, which the next step's bias removes.
#[test]
fn twelve_robots_hold_the_light_object_without_forward_sweeps() {
    let run = |sweeps: &str| {
        let key = format!("physics.joint_sweeps={sweeps}");
        let o = [
            "duration_s=0.5",
            "team.n=12",
            "graph.topology=complete",
            &key,
        ];
        let s = common::run_hold(&format!("sweeps_{sweeps}"), &o).0;
        println!(
            "{key}: {} after {} ticks, max grasp separation {:.2e} m",
            s.status, s.ticks, s.max_grasp_separation_m
        );
        s
    };
    let forward = run("forward");
    assert_eq!(forward.status, "failed", "{:?}", forward.error);
    assert!(forward.ticks < 200, "opened at tick {}", forward.ticks);
    let symmetric = run("symmetric");
    assert_eq!(symmetric.status, "completed", "{:?}", symmetric.error);
    assert!(symmetric.max_grasp_separation_m <= 1e-5);
    for sweeps in ["auto", "exact"] {
        let s = run(sweeps);
        assert_eq!(s.status, "completed", "{sweeps}: {:?}", s.error);
        assert!(s.max_grasp_separation_m <= 1e-12, "{sweeps}");
    }
}

/// Regressions (issue 11): `bench --teams 100000` aborted on an allocation (now refused, status
/// 1); `bench` with the analytic engine at N = 12 panicked in a Cholesky factorisation (now it
/// runs, or reports a divergence with status 1; never a panic).
#[test]
fn bench_refuses_or_reports_instead_of_aborting() {
    let analytic = [
        "bench",
        "--seconds",
        "0.3",
        "--teams",
        "12",
        "--set",
        "physics.engine=analytic",
    ];
    let huge = ["bench", "--seconds", "0.05", "--teams", "100000"];
    for (args, codes) in [(&huge[..], &[1][..]), (&analytic[..], &[0, 1][..])] {
        let out = Command::new(env!("CARGO_BIN_EXE_comanip"))
            .args(args)
            .current_dir(common::repo())
            .output()
            .expect("comanip runs");
        let stderr = String::from_utf8_lossy(&out.stderr);
        println!("{args:?}: {} {stderr}", out.status);
        let code = out.status.code().unwrap_or(-1);
        assert!(
            codes.contains(&code) && !stderr.contains("panicked"),
            "{stderr}"
        );
        assert!(code == 0 || stderr.contains("error:"), "{stderr}");
    }
}

#[test]
fn an_interrupted_run_leaves_a_readable_rrd() {
    let scene = common::hold_scene(&["duration_s=2.0"]);
    let dir = common::out_dir("interrupted");
    let outputs = Outputs::new(&dir, true, true);
    let opts = RunOptions {
        stop: Some(Arc::new(AtomicBool::new(true))),
        ..RunOptions::default()
    };
    let s = run(&scene, &outputs, &opts).unwrap();
    assert_eq!(s.status, "interrupted");
    rerun_verify(outputs.rrd.as_ref().unwrap());
}

#[test]
fn sweep_runs_every_grid_point_and_tabulates_them() {
    use comanip::sweep::{GridAxis, run_sweep};
    let dir = common::out_dir("sweep");
    let grid = vec![
        GridAxis::parse("team.n=2,3").unwrap(),
        GridAxis::parse("graph.topology=line,complete").unwrap(),
    ];
    let scene = common::repo().join("scenes/hold.toml");
    let results = run_sweep(
        &scene,
        &grid,
        &["duration_s=0.2".into(), "record.rrd=false".into()],
        &dir,
    )
    .unwrap();
    assert_eq!(results.len(), 4);
    let table = std::fs::read_to_string(dir.join("sweep.csv")).unwrap();
    let lines: Vec<&str> = table.lines().collect();
    println!("{}", lines[0]);
    assert_eq!(lines.len(), 5);
    let header: Vec<&str> = lines[0].split(',').collect();
    let robots = header.iter().position(|h| *h == "robots").unwrap();
    for line in &lines[1..] {
        let cells: Vec<&str> = line.split(',').collect();
        println!(
            "n = {}, topology = {}, robots = {}",
            cells[0], cells[1], cells[robots]
        );
        assert_eq!(cells[0], cells[robots], "each point ran its own team size");
    }
    for (point, s) in &results {
        assert_eq!(s.status, "completed", "{point:?}");
        let folder = dir.join(point.join(","));
        assert!(folder.join("summary.json").exists() && folder.join("metrics.csv").exists());
    }
    // Array values are separated by ';'.
    let arrays = GridAxis::parse("human.desired_position_m=[0.0,0.0,0.94];[0.1,0.0,0.94]").unwrap();
    assert_eq!(arrays.values, ["[0.0,0.0,0.94]", "[0.1,0.0,0.94]"]);
    // A bad value is reported with its key before anything runs.
    let bad = run_sweep(
        &scene,
        &[GridAxis::parse("team.n=3,1").unwrap()],
        &[],
        &common::out_dir("sweep_bad"),
    );
    let e = format!("{:#}", bad.unwrap_err());
    println!("{e}");
    assert!(e.contains("`team.n`"));
}

#[test]
fn report_renders_the_figures_of_a_run_and_of_a_sweep() {
    let png = |p: &std::path::Path| {
        let bytes = std::fs::read(p).unwrap();
        println!("{}: {} bytes", p.display(), bytes.len());
        assert!(
            bytes.len() > 10_000 && bytes.starts_with(b"\x89PNG\r\n\x1a\n"),
            "{} is not a rendered PNG",
            p.display()
        );
    };
    let (_, _, dir) = common::run_scene_kept(
        common::hold_scene(&["duration_s=0.5", "human.desired_position_m=[0.2,-0.1,0.94]"]),
        "report_run",
    );
    let files = comanip::record::report::report(&dir, None).unwrap();
    assert!(files.len() >= 4);
    files.iter().for_each(|f| png(f));
    let sweep = common::out_dir("report_sweep");
    let grid = [comanip::sweep::GridAxis::parse("gains.k_gamma=0.1,0.3").unwrap()];
    comanip::sweep::run_sweep(
        &common::repo().join("scenes/hold.toml"),
        &grid,
        &["duration_s=0.3".into(), "record.rrd=false".into()],
        &sweep,
    )
    .unwrap();
    let files = comanip::record::report::report(&sweep, None).unwrap();
    assert_eq!(
        files.len(),
        5,
        "the trends and the four overlays: {files:?}"
    );
    assert!(files[0].ends_with("sweep_trends.png"));
    files.iter().for_each(|f| png(f));
    // A sweep without metrics.csv still gets its trends (from sweep.csv).
    let bare = common::out_dir("report_sweep_bare");
    comanip::sweep::run_sweep(
        &common::repo().join("scenes/hold.toml"),
        &grid,
        &[
            "duration_s=0.3".into(),
            "record.rrd=false".into(),
            "record.metrics=false".into(),
        ],
        &bare,
    )
    .unwrap();
    let files = comanip::record::report::report(&bare, None).unwrap();
    assert_eq!(files.len(), 1);
    png(&files[0]);
    // Not a run: a clear error.
    let e = comanip::record::report::report(&common::out_dir("report_empty"), None).unwrap_err();
    assert!(format!("{e}").contains("neither a run"));
}

/// Regression (issue 11): SIGTERM (what `timeout`, systemd and cluster schedulers send) and
/// SIGHUP stop a run like Ctrl-C — summary `interrupted`, whole CSV rows, a readable `.rrd`.
/// `comanip run scenes/hold.toml` for 60 s into `dir`, returned once its metrics.csv has
/// `bytes` bytes.
fn long_hold_run(dir: &std::path::Path, bytes: u64) -> std::process::Child {
    let child = Command::new(env!("CARGO_BIN_EXE_comanip"))
        .args([
            "run",
            "scenes/hold.toml",
            "--force",
            "--duration",
            "60",
            "--out",
        ])
        .arg(dir)
        .current_dir(common::repo())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("comanip runs");
    let t0 = std::time::Instant::now();
    while std::fs::metadata(dir.join("metrics.csv")).map_or(0, |m| m.len()) < bytes {
        assert!(t0.elapsed().as_secs() < 60, "the run did not start");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child
}

#[test]
fn sigterm_and_sighup_end_a_run_like_ctrl_c() {
    for signal in ["TERM", "HUP"] {
        let dir = common::out_dir(&format!("signal_{signal}"));
        // Signal it once it is ticking (metrics.csv has rows).
        let mut child = long_hold_run(&dir, 100_000);
        let csv = dir.join("metrics.csv");
        let kill = Command::new("kill")
            .arg(format!("-{signal}"))
            .arg(child.id().to_string())
            .status()
            .expect("kill runs");
        assert!(kill.success());
        let status = child.wait().expect("comanip exits");
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap())
                .unwrap();
        let text = std::fs::read_to_string(&csv).unwrap();
        let widths: Vec<usize> = text.lines().map(|l| l.split(',').count()).collect();
        println!(
            "SIG{signal}: exit {status}, summary {}, {} rows",
            summary["status"],
            widths.len()
        );
        assert_eq!(summary["status"], "interrupted");
        assert!(widths.iter().all(|&w| w == widths[0]), "a cut CSV row");
        rerun_verify(&dir.join("run.rrd"));
    }
}

/// Regression (issue 11): `comanip bench | head -1` closed the pipe under it and panicked.
#[test]
fn a_closed_stdout_pipe_ends_quietly() {
    use std::io::BufRead;
    let mut child = Command::new(env!("CARGO_BIN_EXE_comanip"))
        .args(["bench", "--seconds", "0.05", "--teams", "3,3,3"])
        .current_dir(common::repo())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("comanip runs");
    let mut first = String::new();
    std::io::BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut first)
        .unwrap();
    // The reader is dropped here: the pipe closes while the bench still has rows to print.
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    println!(
        "first line {first:?}; exit {}; stderr {stderr:?}",
        out.status
    );
    assert!(
        out.status.success() && !stderr.contains("panicked"),
        "{stderr}"
    );
}

/// Regression (issue 11): `report` on a metrics.csv whose last row is cut off (a killed run)
/// indexed out of bounds; now it leaves that row out, and a short row inside the file is an
/// error naming the row.
#[test]
fn report_reads_a_metrics_csv_with_a_cut_last_row() {
    let (_, _, dir) = common::run_scene_kept(common::hold_scene(&["duration_s=0.3"]), "report_cut");
    let csv = dir.join("metrics.csv");
    let text = std::fs::read_to_string(&csv).unwrap();
    std::fs::write(&csv, &text[..text.len() - 40]).unwrap();
    let files = comanip::record::report::report(&dir, Some(&dir.join("figs"))).unwrap();
    assert!(!files.is_empty());
    let mut lines: Vec<&str> = text.lines().collect();
    lines[5] = "0.005,1.0";
    std::fs::write(&csv, lines.join("\n")).unwrap();
    let e = comanip::record::report::report(&dir, Some(&dir.join("figs")))
        .unwrap_err()
        .to_string();
    println!("{e}");
    assert!(e.contains("row 6"), "{e}");
}

/// Regressions (issue 11): a sweep whose point fails still completes the others, tabulates the
/// failure (`status`, `error`) and exits non-zero; a key given in two `--set-grid`s is refused.
#[test]
fn a_sweep_reports_its_failed_points_and_refuses_a_key_twice() {
    let dir = common::out_dir("sweep_failing");
    let sweep = |extra: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_comanip"))
            .args(["sweep", "scenes/paper.toml", "--force", "--out"])
            .arg(&dir)
            .args(["--set", "record.rrd=false", "--set", "duration_s=1.0"])
            .args(extra)
            .current_dir(common::repo())
            .output()
            .expect("comanip runs")
    };
    // Without the admittance's low-pass the study diverges at 0.59 s (tests/adaptive.rs).
    let out = sweep(&["--set-grid", "gains.admittance_filter_s=0,0.5"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    println!("exit {}; {stderr}", out.status);
    assert!(!out.status.success() && stderr.contains("1 of 2 points did not complete"));
    let table = std::fs::read_to_string(dir.join("sweep.csv")).unwrap();
    let rows: Vec<Vec<&str>> = table.lines().map(|l| l.split(',').collect()).collect();
    assert_eq!(
        &rows[0][..3],
        &["gains.admittance_filter_s", "status", "error"]
    );
    assert_eq!((rows[1][1], rows[2][1]), ("failed", "completed"));
    assert!(rows[1][2].contains("diverged") && rows[2][2].is_empty());
    assert!(rows.iter().all(|r| r.len() == rows[0].len()));
    let twice = sweep(&["--set-grid", "gains.k_f=0.5,1", "--set-grid", "gains.k_f=2"]);
    let stderr = String::from_utf8_lossy(&twice.stderr);
    assert!(
        !twice.status.success() && stderr.contains("given twice"),
        "{stderr}"
    );
}

/// Regression (issue 11): a write error (here metrics.csv on /dev/full, a full disk) ends the
/// run as `failed` with its message printed once, and the summary is still written.
#[cfg(target_os = "linux")]
#[test]
fn a_write_error_fails_the_run_once_and_leaves_a_summary() {
    let dir = common::out_dir("disk_full");
    std::os::unix::fs::symlink("/dev/full", dir.join("metrics.csv")).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_comanip"))
        .args(["run", "scenes/hold.toml", "--force", "--duration", "0.5"])
        .args(["--set", "record.rrd=false", "--out"])
        .arg(&dir)
        .current_dir(common::repo())
        .output()
        .expect("comanip runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    println!("exit {}; {stderr}", out.status);
    assert!(!out.status.success());
    assert_eq!(
        stderr.matches("No space left on device").count(),
        1,
        "{stderr}"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["status"], "failed");
}

/// Regression (issue 11): after SIGKILL (nothing can be handled) every metrics.csv row on disk
/// is whole (each write ends at a row boundary and no row straddles a 4 KiB page, where the
/// kernel can cut a write: docs/limits.md), and Rerun's own reader reads the `.rrd` back up to
/// its last flush (the file has no footer: `rrd verify` refuses it).
#[test]
fn after_sigkill_every_metrics_row_on_disk_is_whole() {
    let dir = common::out_dir("sigkill");
    let mut child = long_hold_run(&dir, 100_000);
    let csv = dir.join("metrics.csv");
    // Past the first .rrd flush (after one simulated second): 3 s of rows, then 0.3 s of wall
    // time for the recording's own thread to write it (a byte count of metrics.csv was a
    // proxy for the simulated time that moved with the row's width).
    let t0 = std::time::Instant::now();
    while std::fs::read(&csv).map_or(0, |b| b.iter().filter(|&&c| c == b'\n').count()) < 3001 {
        assert!(t0.elapsed().as_secs() < 60, "the run did not reach 3 s");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    std::thread::sleep(std::time::Duration::from_millis(300));
    child.kill().unwrap();
    child.wait().unwrap();
    let text = std::fs::read_to_string(&csv).unwrap();
    let widths: Vec<usize> = text.lines().map(|l| l.split(',').count()).collect();
    println!(
        "{} rows on disk after SIGKILL, ends with a newline: {}",
        widths.len(),
        text.ends_with('\n')
    );
    assert!(text.ends_with('\n') && widths.iter().all(|&w| w == widths[0]));
    // Whether this kill landed inside a write is chance; that no row past the first straddles
    // a page, which makes every landing safe, is not.
    let mut start = 0;
    let straddling = text
        .split_inclusive('\n')
        .enumerate()
        .filter(|(n, line)| {
            let (first, last) = (start / 4096, (start + line.len() - 1) / 4096);
            start += line.len();
            *n >= 2 && line.len() <= 4096 && first != last
        })
        .count();
    assert_eq!(straddling, 0, "rows straddling a page");
    let read = Command::new(common::rerun_python())
        .args([
            "-W",
            "ignore",
            "-c",
            "import sys; from rerun.experimental import RrdReader; \
             s = RrdReader(sys.argv[1]).stream().collect(); \
             t = s.reader(index='sim_time', contents='/plots/object/**').to_arrow_table(); \
             print(t.num_rows)",
        ])
        .arg(dir.join("run.rrd"))
        .output()
        .expect("the provisioned Python runs");
    let rows: usize = String::from_utf8_lossy(&read.stdout)
        .trim()
        .parse()
        .unwrap_or(0);
    println!(
        "the .rrd read back: {rows} rows of plots/object {}",
        String::from_utf8_lossy(&read.stderr)
    );
    assert!(read.status.success() && rows > 0);
}

/// Regression (issue 11): a sweep point whose grasps are out of reach is refused before any
/// point runs (reachability was checked only when the point ran).
#[test]
fn a_sweep_checks_every_points_reach_before_running() {
    let dir = common::out_dir("sweep_unreachable");
    let out = Command::new(env!("CARGO_BIN_EXE_comanip"))
        .args(["sweep", "scenes/hold.toml", "--force", "--out"])
        .arg(&dir)
        .args(["--set", "duration_s=0.1", "--set", "record.rrd=false"])
        .args(["--set-grid", "team.formation.standoff_m=1.2,6.0"])
        .current_dir(common::repo())
        .output()
        .expect("comanip runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    println!("exit {}; {stderr}", out.status);
    assert!(
        !out.status.success() && stderr.contains("standoff_m=6.0"),
        "{stderr}"
    );
    let ran = std::fs::read_dir(&dir).unwrap().count();
    assert_eq!(ran, 0, "no point ran");
}

/// Regression: `report` on a sweep folder whose sweep.csv has no rows draws nothing, no panic.
#[test]
fn report_on_an_empty_sweep_table() {
    let dir = common::out_dir("sweep_empty");
    std::fs::write(dir.join("sweep.csv"), "gains.k_f,status,error,ticks\n").unwrap();
    let r = comanip::record::report::report(&dir, Some(&dir.join("figs")));
    println!("{r:?}");
}

/// The unit of a recorded signal, from its name alone (the test's own reading of the names,
/// independent of the layout's `unit` field).
fn unit_of(entity: &str) -> &'static str {
    let last = entity.rsplit('/').next().unwrap_or("");
    let parent = entity.rsplit('/').nth(1).unwrap_or("");
    if entity.contains("/pi_hat/") || entity.contains("/pi_true/") {
        return match last.split('_').next() {
            Some("d") => "N·s/m",
            Some("k") => "N/m",
            _ => "N",
        };
    }
    match (parent, last) {
        (_, "displacement_m" | "grasp_separation_m") => "m",
        (_, "grasp_rotation_rad") => "rad",
        (_, "torque_norm" | "residual_moment_Nm") => "N·m",
        (_, l) if l.ends_with("_N") => "N",
        ("position" | "x_v" | "x_rd", _) => "m",
        ("velocity", _) => "m/s",
        ("angular_velocity", _) => "rad/s",
        ("force", _) => "N",
        (_, "fx" | "fy" | "fz") => "N",
        (_, "mx" | "my" | "mz") => "N·m",
        _ => "?",
    }
}

/// Issue 17: every view title, legend name and recorded entity name renders in the viewer's
/// font (no combining marks: "π̂_h" drew as "π" and a box); every plot has one unit; the
/// robots' colours are distinct, the leader's its own and named in the legends.
#[test]
fn viewer_layout_one_unit_per_plot_plain_letters_distinct_colours() {
    use comanip::record::blueprint::{layout, robot_color};
    let combining = |c: char| {
        matches!(c, '\u{300}'..='\u{36F}' | '\u{1AB0}'..='\u{1AFF}' | '\u{1DC0}'..='\u{1DFF}'
            | '\u{20D0}'..='\u{20FF}' | '\u{FE20}'..='\u{FE2F}')
    };
    let (_, m) = common::run_paper("viewer_names", &["duration_s=0.01"]);
    let n = 3;
    let l = layout(
        &m.header,
        n,
        0,
        Some([(10.0, 40.0), (0.0, 400.0), (0.0, 100.0)]),
    );
    let mut strings: Vec<&str> = m.header.iter().map(String::as_str).collect();
    strings.push(&l.team_title);
    let mut plots = 0;
    for p in l.groups.iter().flatten() {
        plots += 1;
        strings.push(&p.title);
        let units: std::collections::BTreeSet<&str> =
            p.series.iter().map(|x| unit_of(&x.entity)).collect();
        println!("{:60} {:?}", p.title, units);
        assert_eq!(
            units.into_iter().collect::<Vec<_>>(),
            vec![p.unit],
            "{} mixes units",
            p.title
        );
        assert!(p.title.ends_with(&format!("[{}]", p.unit)));
        for x in &p.series {
            assert!(m.header.contains(&x.entity), "{} is not recorded", x.entity);
            strings.push(&x.name);
        }
    }
    let bad: Vec<&&str> = strings
        .iter()
        .filter(|s| s.chars().any(combining))
        .collect();
    println!("{} strings of {plots} plots checked", strings.len());
    assert!(bad.is_empty(), "combining marks in {bad:?}");
    // Grasp separation and rotation each have a plot of their own; Fig. 7 has its ranges.
    let find = |t: &str| l.groups.iter().flatten().find(|p| p.title.starts_with(t));
    let sep = find("grasp separation").expect("a grasp separation plot");
    assert!(
        sep.series
            .iter()
            .all(|x| x.entity.ends_with("grasp_separation_m"))
    );
    assert!(find("grasp rotation").is_some());
    let k = find("stiffness").expect("a Fig. 7 stiffness plot");
    let (lo, hi) = k.y_range.expect("Fig. 7 has a y range");
    assert!(
        lo < 0.0 && lo > -200.0 && hi > 400.0 && hi < 600.0,
        "{lo}..{hi}"
    );
    // Per-robot plots: the robot's own colour, the leader named.
    assert_eq!(sep.series[0].name, "robot 1 (leader)");
    for (i, x) in sep.series.iter().enumerate() {
        assert_eq!(x.color, Some(robot_color(i, 0)));
    }
    assert!(l.team_title.contains("leader"));
    for leader in [0, 2] {
        let colours: Vec<_> = (0..9).map(|i| robot_color(i, leader)).collect();
        for a in 0..9 {
            for b in a + 1..9 {
                assert_ne!(
                    colours[a],
                    colours[b],
                    "robots {} and {} share a colour",
                    a + 1,
                    b + 1
                );
            }
        }
    }
}

/// A recorded pose [tx, ty, tz, qx, qy, qz, qw] as an isometry (f32 values widened).
fn iso_of(p: &[f64]) -> comanip::math::Iso3 {
    use comanip::math::{Iso3, Quat};
    let q = nalgebra::Quaternion::new(p[6], p[3], p[4], p[5]);
    Iso3::from_parts(Vec3::new(p[0], p[1], p[2]).into(), Quat::from_quaternion(q))
}

/// `x` as the recording stores it: each component rounded to f32.
fn f32_rounded(x: &comanip::math::Iso3) -> [f64; 7] {
    let t = x.translation.vector;
    let q = x.rotation;
    [t.x, t.y, t.z, q.i, q.j, q.k, q.w].map(|v| v as f32 as f64)
}

/// Issue 17: no visual can drift from its link. The `.rrd`, read back with Rerun's own reader,
/// holds at every frame each link's world pose and each robot's joint positions (f64); at six
/// times over a 2 s paper run every link's recorded pose must be the model's FK at the recorded
/// q, as the recording stores numbers (each component rounded to f32: equal within 1e-9 m and
/// 1e-9 in each quaternion component, up to the quaternion's sign); every visual must hang
/// under its own link with its URDF offset, so the viewer draws it at FK ∘ x_bv (checked
/// in f64 from the recorded parts: within 2e-6 m, the f32 storage of positions of a few
/// metres, and 1e-6 rad).
#[test]
fn every_recorded_visual_sits_on_its_link_at_the_fk_of_the_recorded_joints() {
    let scene = common::run_paper_scene(&["duration_s=2"]);
    recorded_visuals_sit_on_their_links(&scene, "visual_poses");
}

/// Issue 30, item 3: a URDF's meshes (the xArm6's STL, found through `package://`) are in the
/// recording as Asset3D entities, each once (static) with its URDF scale, under its link, and
/// drawn where FK puts them (the checks above, on a 1 s hold run of three xArm6).
#[test]
fn recorded_meshes_sit_on_their_links_at_the_fk_of_the_recorded_joints() {
    let dir = common::out_dir("mesh_scene");
    std::fs::create_dir_all(&dir).unwrap();
    let urdf = common::repo().join("assets/robots/xarm6/xarm6_robot.urdf");
    std::fs::write(
        dir.join("scene.toml"),
        format!(
            "name = \"xarm6\"\nduration_s = 1.0\n[team]\nurdf = {:?}\ntool_frame = \"link6\"\n\
             inertia = \"balance\"\n[object]\nmass_kg = 1.0\nradius_m = 0.3\n",
            urdf.display().to_string()
        ),
    )
    .unwrap();
    let scene = comanip::scene::Scene::load(&dir.join("scene.toml"), &[]).unwrap();
    let meshes = recorded_visuals_sit_on_their_links(&scene, "mesh_poses");
    println!("{meshes} mesh entities");
    // Each robot's six links' meshes (its base's hangs from its root, drawn the same way).
    assert_eq!(meshes, 3 * 6, "three robots, six link meshes each");
}

/// Runs a reader of tests/ with the tests' Rerun SDK and returns the JSON it prints.
fn read_with_rerun(script: &str, args: &[&std::ffi::OsStr]) -> serde_json::Value {
    let out = Command::new(common::rerun_python())
        .arg(common::repo().join("tests").join(script))
        .args(args)
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success(),
        "{script} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON")
}

/// Runs `scene` with its recording and checks every visual of the `.rrd` against the model:
/// each link's pose is FK at the recorded joints, each visual under its link at its URDF
/// offset, each mesh an Asset3D with its scale. Returns how many mesh entities it checked.
fn recorded_visuals_sit_on_their_links(scene: &comanip::scene::Scene, name: &str) -> usize {
    use comanip::model::Shape;
    use comanip::model::kinematics::body_poses;
    let dir = common::out_dir(name);
    let outputs = Outputs::new(&dir, true, false);
    let s = run(scene, &outputs, &RunOptions::default()).expect("run");
    assert_eq!(s.status, "completed");
    let (team, _) = comanip::setup::team(scene).expect("team");
    let mut meshes = std::collections::BTreeSet::new();
    let data = read_with_rerun("read_rrd_poses.py", &[dir.as_os_str(), "6".as_ref()]);
    let nums = |v: &serde_json::Value| -> Vec<f64> {
        v.as_array()
            .expect("array")
            .iter()
            .map(|x| x.as_f64().expect("number"))
            .collect()
    };
    let visuals = data["visuals"].as_object().expect("visuals");
    let (mut n_links, mut n_vis) = (0, 0);
    let (mut worst_stored, mut worst_t, mut worst_r): (f64, f64, f64) = (0.0, 0.0, 0.0);
    let mut times = std::collections::BTreeSet::new();
    for f in data["frames"].as_array().expect("frames") {
        let robot = f["robot"].as_str().unwrap();
        let i: usize = robot.trim_start_matches("robot_").parse::<usize>().unwrap() - 1;
        let model = team.model(i);
        let q = nums(&f["q"]);
        assert_eq!(q.len(), model.ndof());
        times.insert((f["time_s"].as_f64().unwrap() * 1e3).round() as i64);
        let fk = body_poses(model, &team.placements[i], &q);
        let links = f["links"].as_object().expect("links");
        assert_eq!(
            links.len(),
            model.bodies.len(),
            "{robot}: one entity per link"
        );
        for (b, body) in model.bodies.iter().enumerate() {
            let rec = nums(&links[&body.name]);
            // As stored: the recording is FK rounded to f32 (the quaternion up to its sign).
            let want = f32_rounded(&fk[b]);
            let sign = if want[3..]
                .iter()
                .zip(&rec[3..])
                .map(|(a, b)| a * b)
                .sum::<f64>()
                < 0.0
            {
                -1.0
            } else {
                1.0
            };
            for k in 0..7 {
                let w = if k >= 3 { sign * want[k] } else { want[k] };
                worst_stored = worst_stored.max((rec[k] - w).abs());
            }
            n_links += 1;
            // Each visual of this link: under the link's entity, drawn at FK ∘ x_bv.
            for (k, v) in model.visuals.iter().enumerate() {
                if v.body != Some(b) {
                    continue;
                }
                let e = format!("/world/{robot}/{}/visual_{k}", body.name);
                let vis = visuals
                    .get(&e)
                    .unwrap_or_else(|| panic!("{e} not recorded"));
                assert_eq!(
                    vis["parent"].as_str().unwrap(),
                    format!("/world/{robot}/{}", body.name)
                );
                let kinds: Vec<&str> = vis["kinds"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|k| k.as_str().unwrap())
                    .collect();
                match &v.shape {
                    Shape::Mesh { scale, .. } => {
                        assert_eq!(kinds, ["Asset3D"], "{e}");
                        let recorded = nums(&vis["scale"]);
                        for (a, b) in recorded.iter().zip(scale) {
                            assert!(
                                (a - b).abs() < 1e-6,
                                "{e}: scale {recorded:?}, URDF {scale:?}"
                            );
                        }
                        meshes.insert(e.clone());
                    }
                    _ => assert!(!kinds.contains(&"Asset3D"), "{e}: {kinds:?}"),
                }
                let drawn = iso_of(&rec) * iso_of(&nums(&vis["pose"]));
                let truth = fk[b] * v.x_bv;
                worst_t = worst_t.max((drawn.translation.vector - truth.translation.vector).norm());
                worst_r = worst_r.max(drawn.rotation.angle_to(&truth.rotation));
                n_vis += 1;
            }
        }
    }
    println!(
        "{n_links} link poses and {n_vis} visual poses at {} times (ms {:?}): recorded − f32(FK) \
         max {worst_stored:.1e} (limit 1e-9); visual drawn − FK∘x_bv max {worst_t:.2e} m \
         (limit 2e-6), {worst_r:.2e} rad (limit 1e-6)",
        times.len(),
        times
    );
    assert!(times.len() >= 5, "frames at {times:?}");
    let rooted: usize = (0..team.robots())
        .map(|i| {
            team.model(i)
                .visuals
                .iter()
                .filter(|v| v.body.is_some())
                .count()
        })
        .sum();
    assert!(
        n_vis >= rooted,
        "{n_vis} visual poses, {rooted} visuals on links"
    );
    assert!(worst_stored <= 1e-9);
    assert!(worst_t <= 2e-6 && worst_r <= 1e-6);
    common::discard(&dir);
    meshes.len()
}

/// Issue 30, item 8: `--connect URL` streams the recording to a viewer already listening while
/// run.rrd is written. A Rerun gRPC server from the tests' Rerun SDK (`rerun --port P --save`)
/// receives a 1 s paper run; read back with Rerun's reader, what it saved holds the same
/// entities, the same components and the same rows as the file.
#[test]
fn a_live_stream_reaches_a_grpc_server_with_the_files_entities() {
    use std::net::{TcpListener, TcpStream};
    use std::time::{Duration, Instant};
    let dir = common::out_dir("live_stream");
    std::fs::create_dir_all(&dir).unwrap();
    let python = common::rerun_python();
    // The CLI binary itself (the venv's `rerun` is a Python wrapper that would outlive a kill).
    let rerun_cli = std::fs::read_dir(python.parent().unwrap().parent().unwrap().join("lib"))
        .unwrap()
        .map(|e| {
            e.unwrap()
                .path()
                .join("site-packages/rerun_sdk/rerun_cli/rerun")
        })
        .find(|p| p.is_file())
        .expect("the Rerun SDK ships its CLI");
    let port = TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let saved = dir.join("received.rrd");
    /// Stops the server however the test ends.
    struct Server(std::process::Child);
    impl Drop for Server {
        fn drop(&mut self) {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
    let mut server = Server(
        Command::new(&rerun_cli)
            .args(["--port", &port.to_string(), "--save"])
            .arg(&saved)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .expect("the Rerun CLI of the SDK starts"),
    );
    let start = Instant::now();
    while TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "no server on {port}"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    let scene = common::run_paper_scene(&["duration_s=1"]);
    std::fs::create_dir_all(dir.join("run")).unwrap();
    let mut outputs = Outputs::new(&dir.join("run"), true, false);
    outputs.live = Some(comanip::record::Live::Connect(format!(
        "rerun+http://127.0.0.1:{port}/proxy"
    )));
    let s = run(&scene, &outputs, &RunOptions::default()).expect("run");
    assert_eq!(s.status, "completed");
    // The run flushed its stream before returning; the server writes what it got. Wait until
    // the file stops growing, then stop the server as Ctrl-C would.
    let mut size = 0;
    loop {
        std::thread::sleep(Duration::from_millis(500));
        let now = std::fs::metadata(&saved).map(|m| m.len()).unwrap_or(0);
        if now > 0 && now == size {
            break;
        }
        size = now;
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "the server saved nothing"
        );
    }
    let _ = Command::new("kill")
        .args(["-INT", &server.0.id().to_string()])
        .status();
    let _ = server.0.wait();
    let read = |rrd: &std::path::Path| read_with_rerun("read_rrd_entities.py", &[rrd.as_os_str()]);
    let file = read(&dir.join("run/run.rrd"));
    let live = read(&saved);
    let n = file["entities"].as_object().unwrap().len();
    println!(
        "file: {n} entities, rows {}; received: {} entities, rows {}",
        file["rows"],
        live["entities"].as_object().unwrap().len(),
        live["rows"]
    );
    assert!(n > 100, "the paper run records {n} entities");
    assert_eq!(file["entities"], live["entities"]);
    assert_eq!(file["rows"], live["rows"]);
    common::discard(&dir);
}
