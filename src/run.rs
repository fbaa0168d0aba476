//! The tick and the run loop.
//!
//! Every tick (1 ms by default), in this order, each phase timed:
//!
//! 1. **sense**   – each robot reads its own joints and grasp wrench ([`LocalSensors`]);
//! 2. **agents**  – each agent steps on its sensors and inbox, returns torques and a message;
//!    the bus delivers the messages along the graph for a later tick;
//! 3. **actuate** – torques are saturated at the URDF limits and applied to the multibodies;
//! 4. **human**   – the scripted human force is applied at its grasp point;
//! 5. **physics** – one rapier step; grasp-wrench sensors and truth updated; non-finite state
//!    stops the run with an error naming the tick and the quantity;
//! 6. **record**  – the tick's signals go to `metrics.csv` and the `.rrd` buffers.
//!
//! A failed or interrupted run still closes its recording and writes its summary.

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use serde::Serialize;

use crate::control::agent::{Agent, Message};
use crate::control::bus::Bus;
use crate::control::graph::Graph;
use crate::control::hold::HoldAgent;
use crate::math::Vec3;
use crate::record::rrd::{RecordError, RrdWriter};
use crate::record::signals::TickExtras;
use crate::record::{MetricsCsv, Outputs, Row};
use crate::scene::{Scene, SceneError};
use crate::world::{NonFinite, World};

#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error(transparent)]
    Record(#[from] RecordError),
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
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
}

/// Mean wall time per tick of each phase [µs].
#[derive(Clone, Debug, Default, Serialize)]
pub struct PhaseTimes {
    pub sense_us: f64,
    pub agents_us: f64,
    pub actuate_us: f64,
    pub human_us: f64,
    pub physics_us: f64,
    pub record_us: f64,
    pub total_us: f64,
}

/// Tick-time statistics of a `--realtime` run.
#[derive(Clone, Debug, Serialize)]
pub struct RealtimeStats {
    pub missed_deadlines: u64,
    pub tick_time_p50_us: f64,
    pub tick_time_p99_us: f64,
    pub tick_time_max_us: f64,
}

/// `summary.json`. Keys carry their unit (`_m`, `_s`, `_N`, `_Nm`), hence the casing.
#[derive(Clone, Debug, Serialize)]
#[allow(non_snake_case)]
pub struct Summary {
    pub scene: String,
    pub seed: u64,
    pub robots: usize,
    /// `completed`, `interrupted` or `failed`.
    pub status: String,
    pub error: Option<String>,
    pub controller: String,
    pub ticks: u64,
    pub sim_time_s: f64,
    pub wall_time_s: f64,
    pub real_time_factor: f64,
    pub max_grasp_separation_m: f64,
    pub max_grasp_rotation_rad: f64,
    pub max_object_displacement_m: f64,
    pub max_newton_residual_force_N: f64,
    pub max_newton_residual_moment_Nm: f64,
    /// Ticks at which at least one joint torque was saturated, per robot.
    pub saturation_ticks: Vec<u64>,
    pub messages_delivered: u64,
    pub messages_lost: u64,
    pub phase_us_per_tick: PhaseTimes,
    pub realtime: Option<RealtimeStats>,
}

/// Builds the agents of a scene: the hold controller of the simulator core.
pub fn build_agents(
    scene: &Scene,
    setups: Vec<crate::control::agent::RobotSetup>,
) -> Vec<Box<dyn Agent>> {
    setups
        .into_iter()
        .map(|s| {
            Box::new(HoldAgent::new(
                s,
                &scene.gains.hold.kp,
                &scene.gains.hold.kd,
            )) as Box<dyn Agent>
        })
        .collect()
}

/// Runs a scene, writing its outputs into `outputs.dir` (which must exist). Returns the
/// summary; a numerical failure is reported in it (status `failed`) after the recording is
/// closed, and also returned as an error by [`run_to_end`].
pub fn run(scene: &Scene, outputs: &Outputs, opts: &RunOptions) -> Result<Summary, RunError> {
    let (mut world, setups) = World::build(scene)?;
    let graph = Graph::from_spec(&scene.graph, scene.team.n, scene.team.leader - 1)
        .map_err(|(k, m)| SceneError::new(&scene.source, k, m))?;
    let mut bus = Bus::new(
        graph,
        scene.graph.delay_ticks,
        scene.graph.loss_probability,
        scene.seed,
    );
    let mut agents = build_agents(scene, setups);
    let n = world.robots.len();
    let ticks = scene.ticks();
    let initial = world.object_pose().translation.vector;

    let mut extras = TickExtras {
        torque_norms: vec![0.0; n],
    };
    let names = Row::signal_names(&world, &extras, &initial);
    let io = |p: &Path| {
        let path = p.display().to_string();
        move |source| RunError::Io { path, source }
    };
    let mut csv = match &outputs.metrics {
        Some(p) => Some(MetricsCsv::create(p, &names).map_err(io(p))?),
        None => None,
    };
    let mut rrd = match &outputs.rrd {
        Some(p) => Some(RrdWriter::create(p, &world, names.clone())?),
        None => None,
    };
    let every_3d = ((1.0 / (scene.record.rate_3d_hz * scene.physics.dt_s)).round() as u64).max(1);
    let flush_every = ((1.0 / scene.physics.dt_s).round() as u64).max(1);

    let bar = if opts.progress {
        let b = indicatif::ProgressBar::new(ticks);
        b.set_style(
            indicatif::ProgressStyle::with_template("{bar:40} {percent:>3}% sim {msg} eta {eta}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b
    } else {
        indicatif::ProgressBar::hidden()
    };

    let mut row = Row::new();
    let mut times = [Duration::ZERO; 6];
    let mut tick_times_us: Vec<f64> = vec![];
    let mut missed = 0u64;
    let mut max_sep: f64 = 0.0;
    let mut max_rot: f64 = 0.0;
    let mut max_disp: f64 = 0.0;
    let mut max_res_f: f64 = 0.0;
    let mut max_res_m: f64 = 0.0;
    let mut saturation_ticks = vec![0u64; n];
    let mut status = "completed";
    let mut failure: Option<NonFinite> = None;
    let mut outgoing: Vec<Message> = Vec::with_capacity(n);
    let wall0 = Instant::now();
    let mut done = 0u64;
    if let Some(r) = rrd.as_mut() {
        row.fill(&world, &extras, &initial);
        r.push_frame(0, &world);
    }
    for tick in 0..ticks {
        if opts
            .stop
            .as_ref()
            .is_some_and(|s| s.load(Ordering::Relaxed))
        {
            status = "interrupted";
            break;
        }
        let t_start = Instant::now();
        // 1. sense
        let sensors: Vec<_> = (0..n).map(|i| world.sense(i)).collect();
        let t1 = Instant::now();
        // 2. agents
        outgoing.clear();
        let mut torques = Vec::with_capacity(n);
        for (i, agent) in agents.iter_mut().enumerate() {
            let out = agent.step(&sensors[i], bus.inbox(i));
            torques.push(out.torques);
            outgoing.push(out.message);
        }
        bus.exchange(&outgoing);
        let t2 = Instant::now();
        // 3. actuate
        world.clear_forces();
        for (i, tau) in torques.iter_mut().enumerate() {
            if world.actuate(i, tau) > 0 {
                saturation_ticks[i] += 1;
            }
            extras.torque_norms[i] = tau.norm();
        }
        let t3 = Instant::now();
        // 4. human
        world.apply_human();
        let t4 = Instant::now();
        // 5. physics
        let stepped = world.step();
        let t5 = Instant::now();
        // 6. record (also the failing tick, so the recording shows what went wrong)
        row.fill(&world, &extras, &initial);
        if let Some(c) = csv.as_mut() {
            c.row(world.time_s(), &row.values).map_err(io(outputs
                .metrics
                .as_deref()
                .unwrap_or(Path::new("metrics.csv"))))?;
        }
        if let Some(r) = rrd.as_mut() {
            r.push_scalars(world.tick, &row.values);
            if world.tick % every_3d == 0 {
                r.push_frame(world.tick, &world);
            }
            if world.tick % flush_every == 0 {
                r.flush()?;
            }
        }
        for (d, a) in &world.truth.separations {
            max_sep = max_sep.max(*d);
            max_rot = max_rot.max(*a);
        }
        max_disp = max_disp.max((world.object_pose().translation.vector - initial).norm());
        let res = world.truth.newton_residual;
        max_res_f = max_res_f.max(res.fixed_rows::<3>(0).norm());
        max_res_m = max_res_m.max(res.fixed_rows::<3>(3).norm());
        let t6 = Instant::now();
        for (k, (a, b)) in [
            (t_start, t1),
            (t1, t2),
            (t2, t3),
            (t3, t4),
            (t4, t5),
            (t5, t6),
        ]
        .iter()
        .enumerate()
        {
            times[k] += *b - *a;
        }
        done = tick + 1;
        if opts.realtime {
            let dt = Duration::from_secs_f64(scene.physics.dt_s);
            let used = t6 - t_start;
            tick_times_us.push(used.as_secs_f64() * 1e6);
            let deadline = wall0 + dt * (done as u32);
            let now = Instant::now();
            if now > deadline {
                missed += 1;
            } else {
                std::thread::sleep(deadline - now);
            }
        }
        if done.is_multiple_of(100) {
            bar.set_position(done);
            bar.set_message(format!("{:.1} s", world.time_s()));
        }
        if let Err(e) = stepped {
            status = "failed";
            failure = Some(e);
            break;
        }
    }
    bar.finish_and_clear();
    let wall = wall0.elapsed().as_secs_f64();
    if let Some(c) = csv {
        c.finish().map_err(io(outputs
            .metrics
            .as_deref()
            .unwrap_or(Path::new("metrics.csv"))))?;
    }
    if let Some(r) = rrd {
        r.finish()?;
    }
    let per_tick = |d: Duration| {
        if done > 0 {
            d.as_secs_f64() * 1e6 / done as f64
        } else {
            0.0
        }
    };
    let phase = PhaseTimes {
        sense_us: per_tick(times[0]),
        agents_us: per_tick(times[1]),
        actuate_us: per_tick(times[2]),
        human_us: per_tick(times[3]),
        physics_us: per_tick(times[4]),
        record_us: per_tick(times[5]),
        total_us: per_tick(times.iter().sum()),
    };
    let realtime = opts.realtime.then(|| {
        let mut v = tick_times_us.clone();
        v.sort_by(f64::total_cmp);
        let pct = |p: f64| {
            v.get(((v.len() as f64 - 1.0) * p).round() as usize)
                .copied()
                .unwrap_or(0.0)
        };
        RealtimeStats {
            missed_deadlines: missed,
            tick_time_p50_us: pct(0.5),
            tick_time_p99_us: pct(0.99),
            tick_time_max_us: v.last().copied().unwrap_or(0.0),
        }
    });
    let sim_time = done as f64 * scene.physics.dt_s;
    let summary = Summary {
        scene: scene.name.clone(),
        seed: scene.seed,
        robots: n,
        status: status.into(),
        error: failure.as_ref().map(|e| e.to_string()),
        controller: "hold (joint PD + gravity compensation + 1/N of the object's weight)".into(),
        ticks: done,
        sim_time_s: sim_time,
        wall_time_s: wall,
        real_time_factor: if wall > 0.0 { sim_time / wall } else { 0.0 },
        max_grasp_separation_m: max_sep,
        max_grasp_rotation_rad: max_rot,
        max_object_displacement_m: max_disp,
        max_newton_residual_force_N: max_res_f,
        max_newton_residual_moment_Nm: max_res_m,
        saturation_ticks,
        messages_delivered: bus.delivered,
        messages_lost: bus.lost,
        phase_us_per_tick: phase,
        realtime,
    };
    let json = serde_json::to_string_pretty(&summary).unwrap_or_default();
    std::fs::write(&outputs.summary, json + "\n").map_err(io(&outputs.summary))?;
    Ok(summary)
}

/// Object start position helper for tests.
pub fn initial_object_position(scene: &Scene) -> Vec3 {
    Vec3::from(scene.object.position_m)
}
