//! A headless run: a [`Simulation`] stepped tick by tick, each tick's signals to the sinks
//! (`metrics.csv`, the `.rrd`) and the [`SummaryBuilder`], until the scene's duration, Ctrl-C
//! or a numerical failure ([`crate::sim::health`]). A failed or interrupted run still closes
//! its recording and writes its summary.

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use crate::record::rrd::Frame;
use crate::record::rrd::{RecordError, RrdWriter};
use crate::record::sink::{Background, CsvSink, RrdSink, Sink};
use crate::record::{Outputs, Row};
use crate::scene::{Scene, SceneError};
pub use crate::sim::health::{
    DIVERGED_OBJECT_SPEED_MPS, DIVERGED_SEPARATION_M, DIVERGED_SPEED_FACTOR,
};
use crate::sim::signals::TickSignals;
use crate::sim::summary::{Ending, SummaryBuilder};
pub use crate::sim::summary::{
    PhaseTimes, RealtimeStats, RunStatus, Summary, human_params_rel_error,
    human_params_rel_error_xy,
};
use crate::sim::{Simulation, TickReport, health};

#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// The agents in their own processes could not be started.
    #[error(transparent)]
    Agents(#[from] crate::sim::host::HostError),
    #[error(transparent)]
    Record(#[from] RecordError),
    /// (The source is part of the message, not a chained cause, so it is printed once.)
    #[error("{path}: {error}")]
    Io { path: String, error: std::io::Error },
}

/// How to run.
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    /// Pace the ticks to the wall clock (1 tick per `dt`).
    pub realtime: bool,
    /// Show a progress bar (on a terminal).
    pub progress: bool,
    /// Set from outside (Ctrl-C) to stop at the next tick.
    pub stop: Option<Arc<AtomicBool>>,
    /// Evaluate the analytic (Udwadia–Kalaba) grasp wrenches at every tick and compare
    /// (`comanip compare`).
    pub compare: bool,
    /// Where the agents run.
    pub agents: AgentsAt,
}

/// Where the agents run (`--agents`).
#[derive(Clone, Debug, Default)]
pub enum AgentsAt {
    /// Beside the world, stepped in turn, the in-memory bus between them.
    #[default]
    InProcess,
    /// Each in its own process over Zenoh (`processes` or `external`).
    Processes(crate::deploy::plant::PlantOptions),
}

/// The scene's simulation with its agents where `opts` says.
fn simulation(scene: &Scene, opts: &RunOptions) -> Result<Simulation, RunError> {
    match &opts.agents {
        AgentsAt::InProcess => Ok(Simulation::new(scene, opts.compare)?),
        AgentsAt::Processes(_) if scene.team.law == crate::control::laws::CENTRALIZED => {
            Err(RunError::Scene(crate::scene::SceneError::new(
                &scene.source,
                "team.law",
                "the centralized law is one controller for the whole team, in the plant's \
                 process: it cannot run with --agents processes or external",
            )))
        }
        AgentsAt::Processes(plant) => Simulation::with_host(scene, opts.compare, |agents, _bus| {
            let telemetry = agents.iter().map(|a| a.telemetry()).collect();
            let host = crate::deploy::plant::ProcessHost::start(scene, plant, telemetry)?;
            Ok(Box::new(host) as Box<dyn crate::sim::host::AgentHost>)
        })
        .map_err(|e| match e {
            crate::sim::SimError::Scene(e) => RunError::Scene(e),
            crate::sim::SimError::Host(e) => RunError::Agents(e),
        }),
    }
}

fn io_error(p: &Path) -> impl FnOnce(std::io::Error) -> RunError {
    let path = p.display().to_string();
    move |error| RunError::Io { path, error }
}

/// The sinks of `outputs`, created with the signal names.
fn open_sinks(
    scene: &Scene,
    sim: &Simulation,
    outputs: &Outputs,
    names: &[String],
) -> Result<Vec<Box<dyn Sink>>, RunError> {
    let mut sinks: Vec<Box<dyn Sink>> = vec![];
    if let Some(p) = &outputs.metrics {
        sinks.push(Box::new(CsvSink::create(p, names).map_err(io_error(p))?));
    }
    if let Some(p) = &outputs.rrd {
        let mut writer = RrdWriter::create(
            p,
            &sim.world,
            names.to_vec(),
            sim.leader,
            scene.duration_s,
            outputs.live.as_ref(),
        )?;
        writer.push_frame(0, &Frame::of(&sim.world));
        let dt = scene.physics.dt_s;
        // A viewer watching live gets the buffered columns every 0.1 s of simulated time; a
        // file alone after the first second, then every 5 s (fewer, larger chunks).
        let (first_s, every_s) = if outputs.live.is_some() {
            (LIVE_FLUSH_S, LIVE_FLUSH_S)
        } else {
            (1.0, 5.0)
        };
        sinks.push(Box::new(RrdSink {
            writer,
            every_3d: ((1.0 / (scene.record.rate_3d_hz * dt)).round() as u64).max(1),
            first_flush: ((first_s / dt).round() as u64).max(1),
            flush_every: ((every_s / dt).round() as u64).max(1),
        }));
    }
    Ok(sinks)
}

/// How often a recording streamed to a live viewer is flushed [s of simulated time]: with
/// `--realtime`, ten updates a second.
pub const LIVE_FLUSH_S: f64 = 0.1;

/// Paces a `--realtime` run to the wall clock and keeps its tick times.
struct Pacer {
    dt: Duration,
    start: Instant,
    tick_times_us: Vec<f64>,
    missed: u64,
}

impl Pacer {
    /// After tick `done` (1-based) that took `used`: sleeps until its deadline.
    fn wait(&mut self, done: u64, used: Duration) {
        self.tick_times_us.push(used.as_secs_f64() * 1e6);
        let deadline = self.start + self.dt * (done as u32);
        let now = Instant::now();
        if now > deadline {
            self.missed += 1;
        } else {
            std::thread::sleep(deadline - now);
        }
    }

    fn stats(mut self) -> RealtimeStats {
        let v = &mut self.tick_times_us;
        v.sort_by(f64::total_cmp);
        let pct = |p: f64| crate::math::nearest_rank(v, p).unwrap_or(0.0);
        RealtimeStats {
            missed_deadlines: self.missed,
            tick_time_p50_us: pct(0.5),
            tick_time_p99_us: pct(0.99),
            tick_time_max_us: v.last().copied().unwrap_or(0.0),
        }
    }
}

/// The run's end so far: `completed` until a tick fails or the run is stopped.
struct Outcome {
    status: RunStatus,
    error: Option<String>,
}

impl Outcome {
    fn fail(&mut self, e: String) {
        self.status = RunStatus::Failed;
        self.error = Some(e);
    }
}

/// One tick's signals to every sink; the first sink error or non-finite signal is returned.
/// Every recorded signal must be finite: a non-finite estimate or figure is not written
/// (metrics.csv never holds NaN or inf), and the world's own check names the joint or grasp
/// when the state itself went bad.
fn record(
    sinks: &mut Background,
    sim: &Simulation,
    report: &TickReport,
    row: &Row,
    names: &[String],
) -> Result<(), String> {
    let world = &sim.world;
    let tick = world.tick();
    if row.values.len() != names.len() {
        return Err(format!(
            "internal: {} signals at tick {} for {} columns",
            row.values.len(),
            tick,
            names.len()
        ));
    }
    if let Some(k) = row.values.iter().position(|v| !v.is_finite()) {
        return Err(match &report.step_error {
            Some(e) => e.clone(),
            None => format!(
                "non-finite {} at tick {} (t = {:.3} s)",
                names.get(k).map_or("signal", String::as_str),
                tick,
                world.time_s()
            ),
        });
    }
    let frame = sinks
        .frame_every()
        .is_some_and(|k| tick.is_multiple_of(k))
        .then(|| Frame::of(world));
    sinks.record_row(tick, world.time_s(), &row.values, frame)
}

/// Runs a scene, writing its outputs into `outputs.dir` (which must exist). Returns the
/// summary; a numerical failure is reported in it (status `failed`) after the recording is
/// closed.
pub fn run(scene: &Scene, outputs: &Outputs, opts: &RunOptions) -> Result<Summary, RunError> {
    run_with_sinks(scene, outputs, opts, vec![])
}

/// A run's recording: the signals' inputs and row, and the sinks they go to.
struct Recorder {
    row: Row,
    names: Vec<String>,
    initial: crate::math::Vec3,
    /// Every sink, on the recording thread.
    sinks: Background,
}

impl Recorder {
    fn new(
        scene: &Scene,
        sim: &Simulation,
        signals: &TickSignals,
        outputs: &Outputs,
        extra: Vec<Box<dyn Sink>>,
    ) -> Result<Recorder, RunError> {
        let initial = sim.world.object_pose().translation.vector;
        let names = Row::signal_names(&sim.world, signals, &initial);
        let mut sinks = open_sinks(scene, sim, outputs, &names)?;
        for mut s in extra {
            s.start(&names);
            sinks.push(s);
        }
        // The writers on their own thread, up to about a simulated second behind.
        let sinks = Background::start(sinks, 32).map_err(|error| RunError::Io {
            path: "<the recording thread>".into(),
            error,
        })?;
        Ok(Recorder {
            row: Row::new(),
            names,
            initial,
            sinks,
        })
    }

    /// This tick's signals to every sink (also the failing tick's, so the recording shows what
    /// went wrong).
    fn tick(
        &mut self,
        sim: &Simulation,
        report: &TickReport,
        signals: &TickSignals,
    ) -> Result<(), String> {
        self.row
            .fill(&sim.world, signals, &report.torque_norms, &self.initial);
        record(&mut self.sinks, sim, report, &self.row, &self.names)
    }

    /// Closes the files: a failure here is the run's error unless it already had one.
    fn close(self, end: &mut Outcome) {
        if let Err(e) = self.sinks.finish()
            && end.error.is_none()
        {
            end.fail(e);
        }
    }
}

/// [`run`], also recording every tick into `extra` sinks (after the files'; each is told the
/// signal names first).
pub fn run_with_sinks(
    scene: &Scene,
    outputs: &Outputs,
    opts: &RunOptions,
    extra: Vec<Box<dyn Sink>>,
) -> Result<Summary, RunError> {
    let mut sim = simulation(scene, opts)?;
    crate::sim::signals::check_declared(sim.host.telemetry())
        .map_err(|e| RunError::Agents(crate::sim::host::HostError(e)))?;
    // Each tick's signals, computed once for the recording and the summary.
    let mut signals = TickSignals::for_run(scene, &sim);
    let mut recorder = Recorder::new(scene, &sim, &signals, outputs, extra)?;
    let mut summary = SummaryBuilder::new(scene, &sim.world);
    let ticks = scene.ticks();
    let bar = progress_bar(opts.progress, ticks);
    let mut pacer = opts.realtime.then(|| Pacer {
        dt: Duration::from_secs_f64(scene.physics.dt_s),
        start: Instant::now(),
        tick_times_us: vec![],
        missed: 0,
    });
    let mut end = Outcome {
        status: RunStatus::Completed,
        error: None,
    };
    let wall0 = Instant::now();
    let mut done = 0u64;
    while done < ticks {
        if opts
            .stop
            .as_ref()
            .is_some_and(|s| s.load(Ordering::Relaxed))
        {
            end.status = RunStatus::Interrupted;
            break;
        }
        let t_start = Instant::now();
        let report = match sim.tick() {
            Ok(r) => r,
            Err(e) => {
                end.fail(e.to_string());
                break;
            }
        };
        let t_record = Instant::now();
        signals.update(&sim, report.compare.as_ref());
        summary.observe(&report, &signals, sim.seen(), &sim.world);
        if let Err(e) = recorder.tick(&sim, &report, &signals) {
            end.fail(e);
            break;
        }
        summary.add_record_time(t_record.elapsed());
        done += 1;
        if let Some(p) = pacer.as_mut() {
            p.wait(done, t_start.elapsed());
        }
        if done.is_multiple_of(100) {
            bar.set_position(done);
            bar.set_message(format!("{:.1} s", sim.world.time_s()));
        }
        if let Some(e) = report
            .step_error
            .or_else(|| health::diverged(&sim.world, &signals.truth))
        {
            end.fail(e);
            break;
        }
    }
    bar.finish_and_clear();
    let wall_time_s = wall0.elapsed().as_secs_f64();
    sim.host.finish();
    recorder.close(&mut end);
    let ending = Ending {
        status: end.status,
        error: end.error,
        ticks: done,
        wall_time_s,
        realtime: pacer.map(Pacer::stats),
    };
    let summary = summary.finish(ending, scene, &sim);
    if let Some(path) = &outputs.summary {
        let json = serde_json::to_string_pretty(&summary).unwrap_or_default();
        std::fs::write(path, json + "\n").map_err(io_error(path))?;
    }
    Ok(summary)
}

fn progress_bar(show: bool, ticks: u64) -> indicatif::ProgressBar {
    if !show {
        return indicatif::ProgressBar::hidden();
    }
    let b = indicatif::ProgressBar::new(ticks);
    b.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {percent:>3}% sim {msg} eta {eta}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    b
}
