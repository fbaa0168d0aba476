//! Agents in their own processes over Zenoh (issue 14): lock-step is the in-process run
//! exactly; an agent that dies or stops answering stops the run naming the robot and the tick;
//! agents end with their plant; no process outlives its run. Every endpoint is a Unix socket
//! or 127.0.0.1; every test bounds its own time.

mod common;

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The deployment tests run one at a time: each is a plant and three agents on this machine's
/// cores, and the hang test's 100 ms timeout is the one under test.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

fn comanip() -> Command {
    Command::new(env!("CARGO_BIN_EXE_comanip"))
}

/// The `comanip agent` processes of run `run_id` (from /proc), by pid.
fn agents_of(run_id: &str) -> Vec<u32> {
    let mut out = vec![];
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(cmd) = std::fs::read(e.path().join("cmdline")) else {
            continue;
        };
        let cmd = String::from_utf8_lossy(&cmd).replace('\0', " ");
        // A zombie has an empty command line: it is gone but for its parent's reaping.
        if cmd.contains(" agent ") && cmd.contains(run_id) {
            out.push(pid);
        }
    }
    out
}

/// The agent of robot `robot` (1-based) of run `run_id`, once it has started.
fn agent_pid(run_id: &str, robot: usize) -> u32 {
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        for pid in agents_of(run_id) {
            let cmd = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
            let cmd = String::from_utf8_lossy(&cmd).replace('\0', " ");
            if cmd.contains(&format!("--robot {robot} ")) {
                return pid;
            }
        }
        assert!(
            Instant::now() < deadline,
            "robot {robot}'s agent never started"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// A finished plant: its exit status and what it wrote to stderr.
struct Ended {
    status: std::process::ExitStatus,
    stderr: String,
}

/// Waits for `plant` at most `limit`, killing it (and failing) past that.
fn wait_bounded(plant: Plant, limit: Duration) -> Ended {
    let Plant { mut child, log } = plant;
    let start = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            panic!("the plant did not end within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    Ended {
        status,
        stderr: std::fs::read_to_string(log).unwrap_or_default(),
    }
}

/// A plant process; its stdout and stderr (and its agents', which inherit them) go to a
/// file, so that a chatty run can never block on a full pipe.
struct Plant {
    child: Child,
    log: std::path::PathBuf,
}

impl Plant {
    fn id(&self) -> u32 {
        self.child.id()
    }
}

/// Until no agent of `run_id` is left, at most `limit`; returns how long it took.
fn no_agents_left(run_id: &str, limit: Duration) -> Duration {
    let start = Instant::now();
    loop {
        let left = agents_of(run_id);
        if left.is_empty() {
            return start.elapsed();
        }
        assert!(
            start.elapsed() < limit,
            "agents {left:?} of run {run_id} outlived it by {limit:?}"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn signal(pid: u32, sig: &str) {
    let ok = Command::new("kill")
        .args([sig, &pid.to_string()])
        .status()
        .unwrap();
    assert!(ok.success(), "kill {sig} {pid}");
}

/// Starts a paper run into `dir` with `extra` arguments, as the CLI runs it.
fn paper_run(dir: &Path, seconds: f64, extra: &[&str]) -> Plant {
    let log = dir.with_extension("log");
    let file = std::fs::File::create(&log).unwrap();
    let child = comanip()
        .arg("run")
        .arg(common::repo().join("scenes/paper.toml"))
        .args(["--duration", &seconds.to_string()])
        .arg("--out")
        .arg(dir)
        .arg("--force")
        .args(extra)
        .stdout(Stdio::from(file.try_clone().unwrap()))
        .stderr(Stdio::from(file))
        .spawn()
        .unwrap();
    Plant { child, log }
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

/// Item 3: lock-step with one process per robot is the in-process run byte for byte (the
/// paper's scene over 2 s; over 1 s with every payload in JSON; and a delayed, lossy channel
/// over 1 s (one tick of delay: with two
/// the paper's scene diverges at 0.9 s in process as well, docs/study.md), where every agent
/// must wait for the messages the bus would deliver and draw the same losses). The timeout is
/// raised so that a loaded machine cannot fail the comparison; the timeout itself is tested
/// below.
#[test]
fn processes_in_lock_step_are_the_in_process_run_exactly() {
    let _serial = serial();
    for (name, seconds, set) in [
        ("plain", 2.0, vec![]),
        // Every payload in JSON (docs/deployment.md): f64 text that reads back bit for bit.
        ("json", 1.0, vec!["--wire", "json"]),
        (
            "lossy",
            1.0,
            vec![
                "--set",
                "graph.delay_ticks=1",
                "--set",
                "graph.loss_probability=0.2",
            ],
        ),
    ] {
        let inproc = common::out_dir(&format!("deploy_{name}_in_process"));
        let procs = common::out_dir(&format!("deploy_{name}_processes"));
        let run_id = format!("test-identical-{name}-{}", std::process::id());
        let out = wait_bounded(paper_run(&inproc, seconds, &set), Duration::from_secs(600));
        assert!(out.status.success(), "{}", out.stderr);
        let mut args = set.clone();
        args.extend(["--agents", "processes", "--agent-timeout-ms", "20000"]);
        args.extend(["--run-id", &run_id]);
        let start = Instant::now();
        let out = wait_bounded(paper_run(&procs, seconds, &args), Duration::from_secs(600));
        let wall = start.elapsed();
        assert!(out.status.success(), "{}", out.stderr);
        let a = std::fs::read(inproc.join("metrics.csv")).unwrap();
        let b = std::fs::read(procs.join("metrics.csv")).unwrap();
        let s = summary(&procs);
        println!(
            "{name}: {} bytes each, processes in {:.2} s wall; messages delivered {} lost {} \
             (in process: {} / {})",
            a.len(),
            wall.as_secs_f64(),
            s["messages_delivered"],
            s["messages_lost"],
            summary(&inproc)["messages_delivered"],
            summary(&inproc)["messages_lost"],
        );
        assert!(
            a == b,
            "{name}: metrics.csv differs between in-process and processes"
        );
        if name == "lossy" {
            assert!(s["messages_lost"].as_u64().unwrap() > 0);
            assert_eq!(s["messages_lost"], summary(&inproc)["messages_lost"]);
        }
        assert_eq!(s["transport"].as_array().unwrap().len(), 3);
        no_agents_left(&run_id, Duration::from_secs(5));
    }
}

/// Item 5: an agent process that dies stops the plant with an error naming the robot and the
/// tick; the summary says `failed`, the recording is readable, and no agent is left.
#[test]
fn an_agent_that_dies_stops_the_run_naming_robot_and_tick() {
    let _serial = serial();
    let dir = common::out_dir("deploy_agent_dies");
    let run_id = format!("test-dies-{}", std::process::id());
    // Death, not silence: the timeout is raised so that only the kill can end the run.
    let plant = paper_run(
        &dir,
        60.0,
        &[
            "--agents",
            "processes",
            "--run-id",
            &run_id,
            "--agent-timeout-ms",
            "20000",
        ],
    );
    let pid = agent_pid(&run_id, 2);
    std::thread::sleep(Duration::from_millis(1500)); // well into the run
    let killed = Instant::now();
    signal(pid, "-KILL");
    let out = wait_bounded(plant, Duration::from_secs(30));
    println!("the plant ended {:?} after the kill", killed.elapsed());
    assert_eq!(out.status.code(), Some(1), "{}", out.stderr);
    let s = summary(&dir);
    let e = s["error"].as_str().unwrap();
    println!("{e}");
    assert_eq!(s["status"], "failed");
    assert!(e.contains("robot 2") && e.contains("at tick"), "{e}");
    let m = common::Metrics::read(&dir.join("metrics.csv"));
    assert!(
        m.time().len() > 100,
        "the recording holds the run up to the failure"
    );
    no_agents_left(&run_id, Duration::from_secs(5));
}

/// Item 5: an agent that stops answering (SIGSTOP) stops the plant after the lock-step
/// timeout (100 ms by default), naming the robot and the tick; the stopped agent is killed.
#[test]
fn an_agent_that_stops_answering_stops_the_run_at_its_timeout() {
    let _serial = serial();
    let dir = common::out_dir("deploy_agent_hangs");
    let run_id = format!("test-hangs-{}", std::process::id());
    let plant = paper_run(&dir, 60.0, &["--agents", "processes", "--run-id", &run_id]);
    let pid = agent_pid(&run_id, 3);
    std::thread::sleep(Duration::from_millis(1500));
    signal(pid, "-STOP");
    let stopped = Instant::now();
    let out = wait_bounded(plant, Duration::from_secs(30));
    println!("the plant ended {:?} after the stop", stopped.elapsed());
    assert_eq!(out.status.code(), Some(1));
    let s = summary(&dir);
    let e = s["error"].as_str().unwrap();
    println!("{e}");
    assert!(
        e.contains("robot 3 did not answer tick") && e.contains("within 100 ms"),
        "{e}"
    );
    no_agents_left(&run_id, Duration::from_secs(5));
}

/// Item 5: agents whose plant disappears (SIGKILL: no goodbye) exit by themselves.
#[test]
fn agents_exit_when_their_plant_disappears() {
    let _serial = serial();
    let dir = common::out_dir("deploy_plant_dies");
    let run_id = format!("test-plant-dies-{}", std::process::id());
    let mut plant = paper_run(&dir, 60.0, &["--agents", "processes", "--run-id", &run_id]);
    agent_pid(&run_id, 3);
    std::thread::sleep(Duration::from_millis(1000));
    plant.child.kill().unwrap();
    plant.child.wait().unwrap();
    let took = no_agents_left(&run_id, Duration::from_secs(15));
    println!("the agents were gone {took:?} after the plant");
}

/// Item 2: Ctrl-C on the plant ends the run as `interrupted` and ends its agents.
#[test]
fn interrupting_the_plant_ends_its_agents() {
    let _serial = serial();
    let dir = common::out_dir("deploy_interrupt");
    let run_id = format!("test-interrupt-{}", std::process::id());
    let plant = paper_run(&dir, 60.0, &["--agents", "processes", "--run-id", &run_id]);
    agent_pid(&run_id, 1);
    std::thread::sleep(Duration::from_millis(1000));
    signal(plant.id(), "-INT");
    let out = wait_bounded(plant, Duration::from_secs(30));
    assert_eq!(out.status.code(), Some(1));
    assert_eq!(summary(&dir)["status"], "interrupted");
    no_agents_left(&run_id, Duration::from_secs(5));
}

/// Items 2 and 8: the plant waits for agents started by hand (as on other computers, here on
/// 127.0.0.1), runs with them, and refuses one built from another scene.
#[test]
fn external_agents_join_the_plant_and_a_foreign_one_is_refused() {
    let _serial = serial();
    let port = 20_000 + (std::process::id() % 20_000) as u16;
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let scene = common::repo().join("scenes/paper.toml");
    for (name, robot3_set) in [("same", "seed=1"), ("foreign", "seed=2")] {
        let dir = common::out_dir(&format!("deploy_external_{name}"));
        let run_id = format!("test-external-{name}-{}", std::process::id());
        let plant = paper_run(
            &dir,
            0.5,
            &[
                "--agents",
                "external",
                "--listen",
                &endpoint,
                "--run-id",
                &run_id,
                "--wait-agents-s",
                "60",
                "--agent-timeout-ms",
                "20000",
            ],
        );
        let agents: Vec<Child> = (1..=3)
            .map(|i| {
                let set = if i == 3 { robot3_set } else { "seed=1" };
                comanip()
                    .arg("agent")
                    .arg(&scene)
                    .args(["--robot", &i.to_string(), "--run-id", &run_id])
                    .args(["--connect", &endpoint, "--set", set])
                    .args(["--plant-timeout-s", "5"])
                    .stdout(Stdio::null())
                    .stderr(Stdio::null())
                    .spawn()
                    .unwrap()
            })
            .collect();
        let out = wait_bounded(plant, Duration::from_secs(120));
        let s = summary(&dir);
        println!("{name}: {} {}", s["status"], s["error"]);
        if name == "same" {
            assert!(out.status.success(), "{}", out.stderr);
            assert_eq!(s["ticks"], 500);
        } else {
            assert_eq!(s["status"], "failed");
            let e = s["error"].as_str().unwrap();
            assert!(e.contains("robot 3") && e.contains("another scene"), "{e}");
        }
        for mut a in agents {
            let start = Instant::now();
            while a.try_wait().unwrap().is_none() {
                assert!(start.elapsed() < Duration::from_secs(15), "an agent stayed");
                std::thread::sleep(Duration::from_millis(20));
            }
        }
    }
}

/// Item 4: real time on the wall clock at 1 kHz: the run completes without waiting for late
/// agents; every robot's latency and held ticks are in the summary.
#[test]
fn real_time_holds_late_torques_and_reports_each_link() {
    let _serial = serial();
    let dir = common::out_dir("deploy_realtime");
    let run_id = format!("test-realtime-{}", std::process::id());
    let out = wait_bounded(
        paper_run(
            &dir,
            1.0,
            &["--agents", "processes", "--realtime", "--run-id", &run_id],
        ),
        Duration::from_secs(120),
    );
    assert!(out.status.success(), "{}", out.stderr);
    let s = summary(&dir);
    let links = s["transport"].as_array().unwrap();
    assert_eq!(links.len(), 3);
    for l in links {
        println!("{l}");
        let (p50, p99, max) = (
            l["torque_latency_p50_us"].as_f64().unwrap(),
            l["torque_latency_p99_us"].as_f64().unwrap(),
            l["torque_latency_max_us"].as_f64().unwrap(),
        );
        assert!(0.0 < p50 && p50 <= p99 && p99 <= max, "{l}");
        assert!(l["ticks_held"].as_u64().unwrap() < 1000, "{l}");
    }
    assert_eq!(s["ticks"], 1000);
    assert!(s["realtime"]["tick_time_p50_us"].as_f64().unwrap() > 0.0);
    no_agents_left(&run_id, Duration::from_secs(5));
}

/// JSON as docs/deployment.md shows it: objects one key per line, arrays of numbers inline.
fn shown(v: &serde_json::Value, indent: usize) -> String {
    use serde_json::Value;
    let pad = "  ".repeat(indent + 1);
    match v {
        Value::Object(m) if !m.is_empty() => {
            let fields: Vec<String> = m
                .iter()
                .map(|(k, v)| format!("{pad}{}: {}", Value::from(k.as_str()), shown(v, indent + 1)))
                .collect();
            format!("{{\n{}\n{}}}", fields.join(",\n"), "  ".repeat(indent))
        }
        Value::Array(a) if a.iter().any(|x| x.is_array() || x.is_object()) => {
            let items: Vec<String> = a
                .iter()
                .map(|x| format!("{pad}{}", shown(x, indent + 1)))
                .collect();
            format!("[\n{}\n{}]", items.join(",\n"), "  ".repeat(indent))
        }
        Value::Array(a) => {
            let items: Vec<String> = a.iter().map(|x| x.to_string()).collect();
            format!("[{}]", items.join(", "))
        }
        other => other.to_string(),
    }
}

/// Issue 31, item 3: the JSON wire of docs/deployment.md is what comanip writes (robot 2 of
/// scenes/hold.toml at its initial joints, its message as its own chain gives it), each
/// example reads back to the same bytes, a message with only its required fields parses with
/// the defaults, and a NaN is refused by name.
#[test]
fn the_wire_examples_are_the_encoding_itself() {
    use comanip::deploy::{Reply, ToAgent, Wire, decode, encode};
    use comanip::team::{LocalSensors, Message, RobotId};
    use zenoh::bytes::Encoding;
    let json = Encoding::APPLICATION_JSON;
    let scene = common::hold_scene(&[]);
    let (_, belief) = comanip::setup::agent_of(&scene, RobotId(1)).unwrap();
    let q = nalgebra::DVector::from_vec(belief.q_initial.clone());
    let qd = nalgebra::DVector::zeros(q.len());
    let sensors = LocalSensors {
        tick: 0,
        time_s: 0.0,
        q: q.clone(),
        qd: qd.clone(),
        grasp_wrench: comanip::math::Vec6::new(0.0, 0.0, -16.35, 0.0, 0.0, 0.0),
    };
    let frame = belief.operational_frame(q.as_slice(), qd.as_slice());
    let message = belief.pose_message(0, &frame);
    let reply = Reply {
        tick: 0,
        torques: vec![0.0; q.len()],
        telemetry: Default::default(),
        counts: Default::default(),
        fingerprint: comanip::deploy::fingerprint(&scene),
        step_us: 12.5,
    };
    let mut body = String::new();
    for (what, key, bytes) in [
        (
            "sensors",
            "sensors",
            encode(&ToAgent::Sensors(sensors), Wire::Json),
        ),
        ("end", "sensors", encode(&ToAgent::End, Wire::Json)),
        ("message", "message", encode(&message, Wire::Json)),
        ("reply", "torques", encode(&reply, Wire::Json)),
    ] {
        let value: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
        // Read back through the plant's and the agents' own decoder, written again: the same.
        let again = match what {
            "sensors" | "end" => {
                encode(&decode::<ToAgent>(&bytes, &json, what).unwrap(), Wire::Json)
            }
            "message" => encode(&decode::<Message>(&bytes, &json, what).unwrap(), Wire::Json),
            _ => encode(&decode::<Reply>(&bytes, &json, what).unwrap(), Wire::Json),
        };
        assert_eq!(again, bytes, "{what} reads back to other bytes");
        body.push_str(&format!(
            "{what}, on `comanip/<run>/robot/2/{key}`:\n\n```json\n{}\n```\n\n",
            shown(&value, 0)
        ));
    }
    common::figures::publish(
        "docs/deployment.md",
        "wire-json",
        "--test deploy the_wire_examples_are_the_encoding_itself",
        &body,
    );
    // The least a foreign agent may send.
    let minimal = br#"{"from": 1, "sent_tick": 7, "pose": {"rotation": [0, 0, 0, 1], "translation": [1, 2, 3]}, "twist": [0, 0, 0, 0, 0, 0]}"#;
    let m: Message = decode(minimal, &json, "message").unwrap();
    assert_eq!((m.from, m.sent_tick, m.chi_valid_tick), (RobotId(1), 7, 0));
    assert!(m.human_wrench.is_none() && m.chi_v.is_none() && m.payload.is_empty());
    let r: Reply = decode(
        br#"{"tick": 3, "torques": [1.5, -2], "fingerprint": 18446744073709551615}"#,
        &json,
        "reply",
    )
    .unwrap();
    assert_eq!(
        (r.tick, r.torques, r.fingerprint, r.step_us),
        (3, vec![1.5, -2.0], u64::MAX, 0.0)
    );
    let e = decode::<Reply>(
        br#"{"tick": 3, "torques": [NaN], "fingerprint": 1}"#,
        &json,
        "reply",
    )
    .unwrap_err();
    println!("a NaN torque: {e}");
    assert!(
        e.contains("does not parse") && e.contains("not finite"),
        "{e}"
    );
    // A postcard sample is still read as postcard.
    let bytes = encode(&message, Wire::Postcard);
    let m: Message = decode(&bytes, &Encoding::ZENOH_BYTES, "message").unwrap();
    assert_eq!(m.pose, message.pose);
}
