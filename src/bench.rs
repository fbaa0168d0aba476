//! `comanip bench`: wall time per tick by phase and the real-time factor of the closed loop
//! for several team sizes (one core, recording on by default). Numbers are measured, never
//! asserted.

use std::path::Path;

use crate::record::Outputs;
use crate::run::{RunOptions, run};
use crate::scene::Scene;

/// What `bench` measures the closed loop with.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum BenchAgents {
    /// All agents in this process (the phases' table).
    #[default]
    InProcess,
    /// One `comanip agent` process per robot over Zenoh, lock-step (ticks per second and the
    /// transport's share of the tick).
    Processes,
}

/// What `bench` runs.
#[derive(Clone, Debug)]
pub struct BenchOptions {
    /// Simulated seconds per team size.
    pub seconds: f64,
    pub teams: Vec<usize>,
    /// Recording on (as a normal run).
    pub record: bool,
    /// Overrides common to every team size.
    pub set: Vec<String>,
    pub agents: BenchAgents,
    /// Also write the table here as JSON (one object per team size), for scripts that
    /// compare two commits.
    pub json: Option<std::path::PathBuf>,
}

/// Runs the bench and prints its table (and writes it as JSON when asked).
pub fn run_bench(scene: &Path, opts: &BenchOptions) -> anyhow::Result<()> {
    let rows = match opts.agents {
        BenchAgents::Processes => bench_processes(scene, opts)?,
        BenchAgents::InProcess => bench_in_process(scene, opts)?,
    };
    if let Some(path) = &opts.json {
        let doc = serde_json::json!({
            "scene": scene.display().to_string(),
            "seconds": opts.seconds,
            "record": opts.record,
            "set": opts.set,
            "agents": format!("{:?}", opts.agents),
            "rows": rows,
        });
        std::fs::write(path, serde_json::to_string_pretty(&doc)? + "\n")
            .map_err(|e| anyhow::anyhow!("writing {}: {e}", path.display()))?;
        crate::outln!("wrote {}", path.display());
    }
    Ok(())
}

/// The phases' table, in process; one JSON row per team size.
fn bench_in_process(scene: &Path, opts: &BenchOptions) -> anyhow::Result<Vec<serde_json::Value>> {
    let (seconds, record, set) = (opts.seconds, opts.record, &opts.set);
    let mut rows = vec![];
    crate::outln!(
        "{:>3} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>10} {:>8} {:>9}",
        "N",
        "sense",
        "agents",
        "bus",
        "truth",
        "actuate",
        "physics",
        "record",
        "total",
        "µs/tick",
        "RTF",
        "rrd MB"
    );
    for &n in &opts.teams {
        let scene = bench_scene(scene, n, seconds, record, set)?;
        let dir = tempdir(n)?;
        let outputs = Outputs::new(&dir, record, record);
        let summary = completed(n, run(&scene, &outputs, &RunOptions::default())?)?;
        let p = &summary.phase_us_per_tick;
        let rrd_mb = outputs
            .rrd
            .as_ref()
            .and_then(|p| std::fs::metadata(p).ok())
            .map_or(0.0, |m| m.len() as f64 / 1e6);
        crate::outln!(
            "{:>3} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>10.1} {:>8.1} {:>9.2}",
            n,
            p.sense_us,
            p.agents_us,
            p.bus_us,
            p.truth_us,
            p.actuate_us,
            p.physics_us,
            p.record_us,
            p.total_us,
            summary.wall_time_s * 1e6 / summary.ticks.max(1) as f64,
            summary.real_time_factor,
            rrd_mb
        );
        rows.push(serde_json::json!({
            "n": n,
            "engine": scene.physics.engine.to_string(),
            "phase_us_per_tick": p,
            "us_per_tick": summary.wall_time_s * 1e6 / summary.ticks.max(1) as f64,
            "real_time_factor": summary.real_time_factor,
            "rrd_mb": rrd_mb,
        }));
        let _ = std::fs::remove_dir_all(&dir);
    }
    crate::outln!(
        "(µs per tick by phase, one core; RTF = simulated / wall time; rrd MB for {seconds} s; for N > 3 the graph is complete)"
    );
    bench_care();
    Ok(rows)
}

/// The bench's scene for a team of `n`.
fn bench_scene(
    scene: &Path,
    n: usize,
    seconds: f64,
    record: bool,
    set: &[String],
) -> anyhow::Result<Scene> {
    let mut s = set.to_vec();
    s.push(format!("team.n={n}"));
    // NOTE: the graph is complete for N > 3, the same team in every session's table, and the
    // densest traffic (every robot hears every other); long lines still miss figures
    // (docs/limits.md), and a bench must run to its end.
    if n > 3 {
        s.push("graph.topology=\"complete\"".into());
    }
    s.push(format!("duration_s={seconds}"));
    s.push(format!("record.rrd={record}"));
    s.push(format!("record.metrics={record}"));
    Ok(Scene::load(scene, &s)?)
}

/// The summary of a bench run that must have completed.
fn completed(n: usize, summary: crate::run::Summary) -> anyhow::Result<crate::run::Summary> {
    if summary.status != crate::run::RunStatus::Completed {
        anyhow::bail!(
            "N = {n}: run {}: {}",
            summary.status,
            summary.error.unwrap_or_default()
        );
    }
    Ok(summary)
}

/// `bench --agents processes`: the same closed loop with one agent process per robot in
/// lock-step; ticks per second, the agents' phase (their step and the round trip), the
/// slowest agent's own step, and the rest of the agents' phase: the transport.
fn bench_processes(scene: &Path, opts: &BenchOptions) -> anyhow::Result<Vec<serde_json::Value>> {
    let (seconds, record, set) = (opts.seconds, opts.record, &opts.set);
    let mut rows = vec![];
    crate::outln!(
        "{:>3} {:>10} {:>9} {:>11} {:>11} {:>11} {:>10} {:>8}",
        "N",
        "ticks/s",
        "µs/tick",
        "agents µs",
        "step µs",
        "transport",
        "share",
        "RTF"
    );
    for &n in &opts.teams {
        let scene = bench_scene(scene, n, seconds, record, set)?;
        let dir = tempdir(n)?;
        let outputs = Outputs::new(&dir, record, record);
        let mut plant = crate::deploy::plant::PlantOptions::processes();
        // A bench measures, it does not judge: a slow tick on a loaded machine is a number.
        plant.timeout = std::time::Duration::from_secs(30);
        let opts = RunOptions {
            agents: crate::run::AgentsAt::Processes(plant),
            ..RunOptions::default()
        };
        let summary = completed(n, run(&scene, &outputs, &opts)?)?;
        let per_tick = summary.wall_time_s * 1e6 / summary.ticks.max(1) as f64;
        let agents = summary.phase_us_per_tick.agents_us;
        let step = summary
            .transport
            .iter()
            .flatten()
            .map(|t| t.agent_step_mean_us)
            .fold(0.0, f64::max);
        let transport = (agents - step).max(0.0);
        crate::outln!(
            "{:>3} {:>10.0} {:>9.1} {:>11.1} {:>11.1} {:>11.1} {:>9.0}% {:>8.2}",
            n,
            1e6 / per_tick,
            per_tick,
            agents,
            step,
            transport,
            100.0 * transport / per_tick,
            summary.real_time_factor
        );
        rows.push(serde_json::json!({
            "n": n,
            "ticks_per_s": 1e6 / per_tick,
            "us_per_tick": per_tick,
            "agents_us": agents,
            "agent_step_us": step,
            "transport_us": transport,
            "real_time_factor": summary.real_time_factor,
        }));
        let _ = std::fs::remove_dir_all(&dir);
    }
    crate::outln!(
        "(lock-step, one `comanip agent` process per robot over Zenoh on a Unix socket; agents µs \
         = the tick's wait for every robot's torques, step µs = the slowest agent's own mean \
         step, transport = the rest; share = transport / µs per tick)"
    );
    Ok(rows)
}

fn tempdir(n: usize) -> anyhow::Result<std::path::PathBuf> {
    let d = std::env::temp_dir().join(format!("comanip-bench-{}-{n}", std::process::id()));
    std::fs::create_dir_all(&d)?;
    Ok(d)
}

/// µs per Riccati solve: the paper's 12-state virtual-object LQT by the general solver, and
/// the same problem by the per-axis closed form the leader uses.
fn bench_care() {
    use crate::control::care::solve_care;
    use crate::control::lqt::{Feedforward, Lqt};
    use crate::control::reference::Reference;
    let g = crate::control::shared_control::SharedControlGains::default();
    let w = g.lqt_weights(
        crate::math::Vec3::from_element(50.0),
        crate::math::Vec3::from_element(20.0),
        crate::math::Vec3::new(0.0, 0.0, 0.94),
    );
    let spec = crate::scene::TrajectorySpec {
        kind: crate::scene::TrajectoryKind::Circle,
        ..Default::default()
    };
    let reference = Reference::from_spec(&spec, &crate::math::Iso3::identity());
    let Ok(lqt) = Lqt::solve(&w, &reference, Feedforward::Exosystem) else {
        return;
    };
    let (a, b, q, r) = lqt.stacked_problem();
    let n = 50;
    let t0 = std::time::Instant::now();
    for _ in 0..n {
        std::hint::black_box(solve_care(&a, &b, &q, &r).ok());
    }
    let general = t0.elapsed().as_secs_f64() * 1e6 / n as f64;
    let m = 20_000;
    let t0 = std::time::Instant::now();
    for _ in 0..m {
        std::hint::black_box(
            Lqt::solve(std::hint::black_box(&w), &reference, Feedforward::Exosystem).ok(),
        );
    }
    let axis = t0.elapsed().as_secs_f64() * 1e6 / m as f64;
    crate::outln!(
        "CARE, the paper's 12-state LQT: general solver (matrix sign + Newton) {general:.0} µs per solve; \
         per-axis closed form with the exosystem Sylvester equations {axis:.1} µs per solve"
    );
}
