//! Your own controller (issue 31): laws registered from outside comanip's built-ins and
//! selected by the scene, against a second implementation (the hold law rewritten on the public
//! API reproduces the built-in's run), the interface's refusals and safety (a law that returns
//! the wrong number of torques, NaN, an oversized message or panics stops the run as failed,
//! naming the robot and the tick, with the summary and the recording written), and the
//! centralized baseline against its closed form (exact models: no internal wrench).

use std::sync::Once;
use std::sync::atomic::{AtomicU64, Ordering};

use comanip::control::agent::{Agent, Belief, LocalSensors, Message};
use comanip::control::hold::HoldLaw;
use comanip::control::laws::{self, LawInput, MESSAGE_PAYLOAD_MAX};
use comanip::model::dynamics;
use nalgebra::DVector;

mod common;

/// The hold law (joint PD at the initial joints, gravity and the object's weight share
/// compensated) written on the public API only, as a user's crate would.
struct PublicHold {
    belief: Belief,
    kp: DVector<f64>,
    kd: DVector<f64>,
    /// Misbehave this way at this tick (robot 2 only).
    fault: Fault,
}

#[derive(Clone, Copy, PartialEq)]
enum Fault {
    None,
    Length,
    NaN,
    Payload,
    Panic,
}

/// The tick at which a faulty law misbehaves.
const FAULT_TICK: u64 = 50;

impl Agent for PublicHold {
    fn step(
        &mut self,
        s: &LocalSensors,
        _inbox: &[Message],
        torques: &mut DVector<f64>,
    ) -> Message {
        let b = &self.belief;
        let frame = b.operational_frame(s.q.as_slice(), s.qd.as_slice());
        let q_hold = DVector::from_column_slice(&b.q_initial);
        let g = dynamics::gravity(&b.model, &b.x_wr, s.q.as_slice());
        let share = HoldLaw::weight_share(b, &frame.pose);
        let pd = self.kp.component_mul(&(&q_hold - &s.q)) - self.kd.component_mul(&s.qd);
        torques
            .copy_from(&(pd + g + &s.qd * b.joint_friction + frame.jacobian.transpose() * share));
        let mut message = b.pose_message(s.tick, &frame);
        if s.tick == FAULT_TICK && b.id.0 == 1 {
            match self.fault {
                Fault::None => {}
                Fault::Length => *torques = DVector::zeros(torques.len() - 1),
                Fault::NaN => torques[3] = f64::NAN,
                Fault::Payload => message.payload = vec![1.0; MESSAGE_PAYLOAD_MAX + 1],
                Fault::Panic => panic!("the law's own bug"),
            }
        }
        message
    }
}

/// The hold law above declaring two signals of its own (issue 31: a user law's signals are
/// recorded by declaring them): the tick it stepped on and its own ‖τ‖.
struct Signalling {
    hold: PublicHold,
    names: [&'static str; 2],
    last: [f64; 2],
}

impl Agent for Signalling {
    fn step(&mut self, s: &LocalSensors, inbox: &[Message], torques: &mut DVector<f64>) -> Message {
        let m = self.hold.step(s, inbox, torques);
        self.last = [s.tick as f64, torques.norm()];
        m
    }

    fn telemetry(&self) -> comanip::control::agent::Telemetry {
        comanip::control::agent::Telemetry {
            signals: self
                .names
                .iter()
                .zip(self.last)
                .map(|(n, v)| (n.to_string(), v))
                .collect(),
            ..Default::default()
        }
    }
}

/// Robots a `probe` law was built for, a bit each.
static PROBED: AtomicU64 = AtomicU64::new(0);

fn register_test_laws() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let hold = |fault: Fault| {
            move |input: &LawInput| -> Result<Box<dyn Agent>, String> {
                Ok(Box::new(PublicHold {
                    belief: input.belief.clone(),
                    kp: DVector::from_column_slice(&input.gains.hold_kp),
                    kd: DVector::from_column_slice(&input.gains.hold_kd),
                    fault,
                }))
            }
        };
        for (name, fault) in [
            ("public_hold", Fault::None),
            ("bad_length", Fault::Length),
            ("bad_nan", Fault::NaN),
            ("bad_payload", Fault::Payload),
            ("bad_panic", Fault::Panic),
        ] {
            laws::register(name, hold(fault)).unwrap();
        }
        for (name, names) in [
            ("signalling", ["tick", "own_torque_norm"]),
            ("bad_signal", ["tick", "a/b"]),
        ] {
            laws::register(
                name,
                move |input: &LawInput| -> Result<Box<dyn Agent>, String> {
                    Ok(Box::new(Signalling {
                        hold: PublicHold {
                            belief: input.belief.clone(),
                            kp: DVector::from_column_slice(&input.gains.hold_kp),
                            kd: DVector::from_column_slice(&input.gains.hold_kd),
                            fault: Fault::None,
                        },
                        names,
                        last: [0.0; 2],
                    }))
                },
            )
            .unwrap();
        }
        laws::register("probe", move |input: &LawInput| {
            PROBED.fetch_or(1 << input.belief.id.0, Ordering::SeqCst);
            hold(Fault::None)(input)
        })
        .unwrap();
    });
}

/// A registered law runs where the scene selects it: the hold law on the public API gives the
/// built-in hold law's run, the object's pose, the grasp wrenches and the torques to 1e-12.
#[test]
fn the_hold_law_on_the_public_api_reproduces_the_built_in() {
    register_test_laws();
    let (a, built_in) = common::run_hold("laws_builtin_hold", &["duration_s=1.0"]);
    let (b, public) = common::run_hold(
        "laws_public_hold",
        &["duration_s=1.0", "team.law=\"public_hold\""],
    );
    assert_eq!(
        (a.status.to_string(), b.status.to_string()),
        ("completed".into(), "completed".into())
    );
    let columns: Vec<&String> = built_in
        .header
        .iter()
        .filter(|h| {
            h.starts_with("plots/object/")
                || h.contains("/grasp_wrench/")
                || h.ends_with("/torque_norm")
        })
        .collect();
    assert!(columns.len() > 20, "{} columns", columns.len());
    let mut worst: f64 = 0.0;
    for c in &columns {
        let (x, y) = (built_in.column(c), public.column(c));
        assert_eq!(x.len(), y.len());
        for (u, v) in x.iter().zip(&y) {
            worst = worst.max((u - v).abs() / (1.0 + u.abs()));
        }
    }
    println!(
        "{} columns over 1000 ticks: largest difference {worst:.2e} (tolerance 1e-12)",
        columns.len()
    );
    assert!(worst <= 1e-12);
}

/// A law's declared signals are columns of metrics.csv (and series of the .rrd, which take the
/// same names): the tick each robot stepped on, and its own ‖τ‖ equal to the world's recorded
/// ‖τ_i‖ (the hold law stays within the efforts, so saturation changes nothing). A name that
/// would not make one clean column is refused before the run. The impedance baseline declares
/// its own: with K isotropic its spring force is K times its position error at every tick.
#[test]
fn a_laws_declared_signals_are_recorded() {
    register_test_laws();
    let (s, m) = common::run_hold(
        "laws_signals",
        &["duration_s=0.2", "team.law=\"signalling\""],
    );
    assert_eq!(s.status.to_string(), "completed", "{:?}", s.error);
    let mut worst: f64 = 0.0;
    for r in 1..=3 {
        let ticks = m.column(&format!("plots/robot_{r}/signals/tick"));
        assert_eq!(ticks, (0..200).map(|k| k as f64).collect::<Vec<_>>());
        let own = m.column(&format!("plots/robot_{r}/signals/own_torque_norm"));
        let recorded = m.column(&format!("plots/robot_{r}/torque_norm"));
        for (a, b) in own.iter().zip(&recorded) {
            worst = worst.max((a - b).abs() / (1.0 + b.abs()));
        }
    }
    println!("a law's own ‖τ‖ against the recorded ‖τ_i‖: largest difference {worst:.1e}");
    assert!(worst <= 1e-12);

    let scene = common::hold_scene(&["duration_s=0.1", "team.law=\"bad_signal\""]);
    let e = comanip::run::run(
        &scene,
        &comanip::record::Outputs::none(),
        &Default::default(),
    )
    .unwrap_err()
    .to_string();
    println!("a bad name: {e}");
    assert!(
        e.contains("robot 1's law declares a signal named \"a/b\""),
        "{e}"
    );

    let mut scene = common::run_paper_scene(&["duration_s=0.3", "team.law=\"impedance\""]);
    scene.record.rrd = false;
    let (s, m) = common::run_scene(scene, "laws_impedance_signals");
    assert_eq!(s.status.to_string(), "completed", "{:?}", s.error);
    let e = m.column("plots/robot_2/signals/position_error_m");
    let f = m.column("plots/robot_2/signals/spring_force_N");
    assert!(
        m.header
            .iter()
            .any(|h| h == "plots/robot_2/signals/damper_force_N")
    );
    let k = f[299] / e[299];
    let spread = e
        .iter()
        .zip(&f)
        .filter(|(e, _)| **e > 1e-9)
        .map(|(e, f)| (f / e - k).abs() / k)
        .fold(0.0, f64::max);
    println!("impedance: K = {k:.3} N/m from the recorded signals, spread {spread:.1e}");
    assert!(k > 0.0 && spread <= 1e-9);
}

/// `team.robots[k].law` selects a law for one robot, and only that robot's is built.
#[test]
fn a_robot_runs_its_own_law() {
    register_test_laws();
    PROBED.store(0, Ordering::SeqCst);
    let (s, _) = common::run_hold(
        "laws_probe",
        &["duration_s=0.2", "team.robots=[{}, {law = \"probe\"}, {}]"],
    );
    assert_eq!(s.status.to_string(), "completed");
    assert_eq!(PROBED.load(Ordering::SeqCst), 0b010);
}

/// A law that misbehaves stops the run as failed, with an error naming the robot and the tick;
/// the summary and the recording are written.
#[test]
fn a_misbehaving_law_stops_the_run_naming_the_robot_and_the_tick() {
    register_test_laws();
    for (law, expect) in [
        ("bad_length", "returned 7 torques, expected 8"),
        ("bad_nan", "non-finite torque of joint"),
        ("bad_payload", "more than the limit"),
        ("bad_panic", "panicked: the law's own bug"),
    ] {
        let scene = common::hold_scene(&["duration_s=0.2", &format!("team.law=\"{law}\"")]);
        let dir = common::out_dir(&format!("laws_{law}"));
        let outputs = comanip::record::Outputs::new(&dir, true, true);
        let s = comanip::run::run(&scene, &outputs, &comanip::run::RunOptions::default()).unwrap();
        let error = s.error.clone().unwrap_or_default();
        println!("{law}: {} — {error}", s.status);
        assert_eq!(s.status.to_string(), "failed");
        assert!(
            error.contains("robot 2") && error.contains(&format!("tick {FAULT_TICK}")),
            "{error}"
        );
        assert!(error.contains(expect), "{error}");
        let summary = std::fs::read_to_string(dir.join("summary.json")).unwrap();
        assert!(summary.contains("\"failed\""));
        let rrd = std::fs::metadata(dir.join("run.rrd")).unwrap().len();
        assert!(rrd > 1000, "run.rrd has {rrd} bytes");
        assert_eq!(
            common::Metrics::read(&dir.join("metrics.csv")).rows.len() as u64,
            s.ticks
        );
        common::discard(&dir);
    }
}

/// Names a scene cannot use, and names a program cannot register.
#[test]
fn unknown_and_misplaced_laws_are_refused_naming_the_key() {
    register_test_laws();
    let path = common::repo().join("scenes/hold.toml");
    let refused = |o: &[&str]| {
        let o: Vec<String> = o.iter().map(|s| s.to_string()).collect();
        let e = comanip::scene::Scene::load(&path, &o)
            .and_then(|s| comanip::setup::check(&s))
            .unwrap_err()
            .to_string();
        println!("{e}");
        e
    };
    let e = refused(&["team.law=\"nope\""]);
    assert!(
        e.contains("`team.law`") && e.contains("\"public_hold\"") && e.contains("\"impedance\"")
    );
    let e = refused(&["team.robots=[{}, {law = \"nope\"}, {}]"]);
    assert!(e.contains("`team.robots[1].law`"));
    let e = refused(&["team.robots=[{}, {law = \"centralized\"}, {}]"]);
    assert!(e.contains("`team.robots[1].law`") && e.contains("whole team"));
    let e = refused(&["laws.nope.k=1"]);
    assert!(e.contains("`laws.nope`"));
    let e = refused(&["team.law=\"impedance\"", "laws.impedance.stiffness=3"]);
    assert!(e.contains("`laws.impedance`") && e.contains("stiffness"));
    let e = refused(&["team.law=\"centralized\"", "laws.centralized.omega=3"]);
    assert!(e.contains("`laws.centralized`") && e.contains("omega_rad_s"));
    let ok = |_: &LawInput| -> Result<Box<dyn Agent>, String> { Err("never built".into()) };
    for name in [
        "paper",
        "centralized",
        "impedance",
        "public_hold",
        "",
        "a b",
    ] {
        let e = laws::register(name, ok).unwrap_err();
        println!("register({name:?}): {e}");
    }
}

/// The centralized law knows the truth: with the exact models its computed torque and its
/// internal-force projection hold the object at rest with no internal wrench, up to the
/// physics' own error (rapier's grasp solve), and with the human pushing the internal wrench
/// stays at the millinewton level.
#[test]
fn the_centralized_law_leaves_no_internal_wrench_with_exact_models() {
    let still = [
        "duration_s=2.0",
        "team.law=\"centralized\"",
        "human.enabled=false",
        "team.leader_layer=\"reference\"",
        "trajectory.kind=\"hold\"",
    ];
    // A figure of a run's summary (∞ where the summary has none).
    let figures = |s: &comanip::run::Summary| {
        let v = serde_json::to_value(s).unwrap();
        move |k: &str| v[k].as_f64().unwrap_or(f64::INFINITY)
    };
    let (s, _) = common::run_paper("laws_centralized_still", &still);
    let get = figures(&s);
    println!(
        "at rest: h_int p50 {:.2e} N, final {:.2e} N; tracking RMS {:.2e} m",
        get("internal_wrench_error_p50_N"),
        get("internal_wrench_error_final_N"),
        get("tracking_error_pos_rms_m")
    );
    assert_eq!(s.status.to_string(), "completed");
    assert!(get("internal_wrench_error_final_N") < 1e-6);
    assert!(get("tracking_error_pos_rms_m") < 1e-7);
    let (s, _) = common::run_paper(
        "laws_centralized_human",
        &[
            "duration_s=2.0",
            "team.law=\"centralized\"",
            "trajectory.kind=\"hold\"",
        ],
    );
    let get = figures(&s);
    println!(
        "with the human: h_int p50 {:.2e} N, final {:.2e} N; tracking RMS {:.2e} m; human force {:.1} N",
        get("internal_wrench_error_p50_N"),
        get("internal_wrench_error_final_N"),
        get("tracking_error_pos_rms_m"),
        get("human_force_mean_N")
    );
    assert_eq!(s.status.to_string(), "completed");
    assert!(get("internal_wrench_error_p50_N") < 0.01);
    // The paper's circle (5 s, seed 1) within the Smart SiX's efforts: with the dynamically
    // consistent inverse in place of the kinematic one the arms took the motion and the run
    // saturated for 1664 ticks, h_int p50 0.17 N and tracking RMS 63 mm.
    let (s, _) = common::run_paper(
        "laws_centralized_circle",
        &["duration_s=5.0", "team.law=\"centralized\""],
    );
    let get = figures(&s);
    let saturated: u64 = s.saturation_ticks.iter().sum();
    println!(
        "on the circle: h_int p50 {:.2e} N; tracking RMS {:.2e} m; {saturated} saturated ticks",
        get("internal_wrench_error_p50_N"),
        get("tracking_error_pos_rms_m"),
    );
    assert_eq!(s.status.to_string(), "completed");
    assert_eq!(saturated, 0);
    assert!(get("internal_wrench_error_p50_N") < 0.05);
    assert!(get("tracking_error_pos_rms_m") < 1e-4);
}

/// `comanip baselines` runs every law at every seed and tabulates the runs' own summaries: each
/// row of baselines.csv is its folder's summary.json, the table's mean is the seeds' mean, the
/// ratio is the paper's law against the other, and the figure is written. An unknown law is
/// refused before anything runs.
#[test]
fn baselines_tabulates_every_law_and_seed_from_their_summaries() {
    let dir = common::out_dir("baselines");
    let run = |laws: &str| {
        std::process::Command::new(env!("CARGO_BIN_EXE_comanip"))
            .args([
                "baselines",
                "scenes/paper.toml",
                "--laws",
                laws,
                "--seeds",
                "1,2",
            ])
            .args(["--set", "duration_s=1.5", "--force", "--out"])
            .arg(&dir)
            .current_dir(common::repo())
            .output()
            .expect("comanip runs")
    };
    let out = run("paper,nope");
    let stderr = String::from_utf8_lossy(&out.stderr);
    println!("{stderr}");
    assert!(!out.status.success() && stderr.contains("nope") && stderr.contains("impedance"));
    assert!(!dir.join("paper-seed1").exists(), "nothing ran");
    let out = run("paper,centralized");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let csv = std::fs::read_to_string(dir.join("baselines.csv")).unwrap();
    let rows: Vec<Vec<&str>> = csv.lines().map(|l| l.split(',').collect()).collect();
    let column = |name: &str| rows[0].iter().position(|c| *c == name).unwrap();
    let p50 = column("internal_wrench_error_p50_N");
    assert_eq!(rows.len(), 5, "{csv}");
    let mut by_law = std::collections::BTreeMap::<&str, Vec<f64>>::new();
    for row in &rows[1..] {
        let summary: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(
                dir.join(format!("{}-seed{}", row[0], row[1]))
                    .join("summary.json"),
            )
            .unwrap(),
        )
        .unwrap();
        assert_eq!(summary["seed"].to_string(), row[1]);
        assert_eq!(summary["status"], row[2]);
        let value: f64 = row[p50].parse().unwrap();
        assert_eq!(
            value,
            summary["internal_wrench_error_p50_N"].as_f64().unwrap()
        );
        by_law.entry(row[0]).or_default().push(value);
    }
    let md = std::fs::read_to_string(dir.join("baselines.md")).unwrap();
    println!("{md}");
    let mean = |law: &str| by_law[law].iter().sum::<f64>() / 2.0;
    let paper_row = md.lines().find(|l| l.starts_with("| paper |")).unwrap();
    let cell: Vec<&str> = paper_row.split('|').map(str::trim).collect();
    let shown: f64 = cell[3].split(' ').next().unwrap().parse().unwrap();
    assert!(
        (shown - mean("paper")).abs() <= 5e-3 * mean("paper"),
        "{shown} vs {}",
        mean("paper")
    );
    let ratios: Vec<f64> = (0..2)
        .map(|k| by_law["centralized"][k] / by_law["paper"][k])
        .collect();
    let lo = ratios.iter().copied().fold(f64::INFINITY, f64::min);
    println!("centralized over paper: {ratios:?}");
    let line = md.lines().find(|l| l.contains("centralized's is")).unwrap();
    assert!(line.ends_with("the paper law's, on 2 seed(s) (both completed)."));
    let given: f64 = line
        .split(" is ")
        .nth(1)
        .unwrap()
        .split('×')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!((given - lo).abs() <= 5e-3 * lo, "{given} vs {lo}");
    assert!(std::fs::metadata(dir.join("baselines.png")).unwrap().len() > 10_000);
}

/// Item 4's comparison, docs/controllers.md's `baselines-*` blocks: `comanip baselines` on
/// scenes/paper.toml (20 s, seeds 1–3), as the scene is and with the human wrench summed over
/// the leader's tree. The centralized law, which knows the truth, has the lowest internal
/// wrench; the paper's law's is lower than the impedance law's by more than 100× on every
/// seed (the impedance law's over its run up to where it stopped; a run that stopped within
/// its first second has no p50 and counts as infinite).
#[test]
fn the_papers_law_against_the_baselines_on_the_papers_scene() {
    for (block, set) in [
        ("baselines-consensus", None),
        ("baselines-tree", Some("gains.human_wrench_sum=tree")),
    ] {
        let dir = common::out_dir(block);
        let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_comanip"));
        cmd.args(["baselines", "scenes/paper.toml", "--force", "--out"])
            .arg(&dir)
            .current_dir(common::repo());
        if let Some(set) = set {
            cmd.args(["--set", set]);
        }
        let out = cmd.output().expect("comanip runs");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let summary = |law: &str, seed: u64| -> serde_json::Value {
            let path = dir.join(format!("{law}-seed{seed}/summary.json"));
            serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
        };
        for seed in 1..=3 {
            let p50 = |law: &str| {
                summary(law, seed)["internal_wrench_error_p50_N"]
                    .as_f64()
                    .unwrap_or(f64::INFINITY)
            };
            let (paper, impedance, centralized) =
                (p50("paper"), p50("impedance"), p50("centralized"));
            println!(
                "{block}, seed {seed}: h_int p50 paper {paper:.3} N, impedance {impedance:.1} N, \
                 centralized {centralized:.2e} N"
            );
            assert_eq!(summary("paper", seed)["status"], "completed");
            assert_eq!(summary("centralized", seed)["status"], "completed");
            assert!(centralized < paper && impedance > 100.0 * paper);
        }
        let md = std::fs::read_to_string(dir.join("baselines.md")).unwrap();
        common::figures::publish(
            "docs/controllers.md",
            block,
            "--test laws the_papers_law_against_the_baselines_on_the_papers_scene",
            &md,
        );
    }
}
