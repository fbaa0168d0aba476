//! The plant's side: a Zenoh router that publishes every robot's sensors each tick and takes
//! its torques back, with the agents spawned as child processes (`--agents processes`) or
//! started elsewhere (`--agents external`).
//!
//! Lock-step (the default): the tick waits for every robot's reply to its sensors; one that
//! does not come within the timeout, or an agent that leaves (its process exits, its
//! liveliness token ends), stops the run with an error naming the robot and the tick.
//! Real time (`--realtime`): the tick waits for the replies at most half a tick after the
//! sensors went out; a robot whose reply is not in keeps its last torques (zero-order hold)
//! and the tick is counted as held for it.

use std::collections::VecDeque;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{Receiver, RecvTimeoutError, channel};
use std::time::{Duration, Instant};

use nalgebra::DVector;
use zenoh::Wait;
use zenoh::qos::CongestionControl;
use zenoh::sample::SampleKind;

use super::{Keys, LinkCounts, Reply, ToAgent, Wire, config, decode, encode, fingerprint};
use crate::control::agent::Telemetry;
use crate::scene::Scene;
use crate::sim::host::{AgentHost, HostError, TransportStats};
use crate::team::{LocalSensors, Message, RobotId};

/// How the agents are started.
#[derive(Clone, Debug)]
pub enum Launch {
    /// One `comanip agent` child per robot (this binary), on a Unix socket of this machine.
    Processes,
    /// Agents started elsewhere: wait this long for all of them to join.
    External { wait: Duration },
}

/// The plant's transport settings.
#[derive(Clone, Debug)]
pub struct PlantOptions {
    pub launch: Launch,
    /// The run's id in the key expressions.
    pub run_id: String,
    /// Endpoints the plant listens on (`--agents external`; e.g. `tcp/0.0.0.0:7447`).
    pub listen: Vec<String>,
    /// Endpoints it connects to (another router).
    pub connect: Vec<String>,
    /// Real-time mode: never wait longer than half a tick for a reply.
    pub realtime: bool,
    /// Lock-step: an agent that does not answer a tick within this stops the run.
    pub timeout: Duration,
    /// How it encodes the sensors (and how the agents it spawns encode theirs).
    pub wire: Wire,
}

impl PlantOptions {
    /// Processes on this machine, lock-step, 100 ms timeout.
    pub fn processes() -> PlantOptions {
        PlantOptions {
            launch: Launch::Processes,
            run_id: format!(
                "{}-{}",
                std::process::id(),
                std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map_or(0, |d| d.subsec_nanos())
            ),
            listen: vec![],
            connect: vec![],
            realtime: false,
            timeout: Duration::from_millis(100),
            wire: Wire::Postcard,
        }
    }
}

enum Event {
    Reply(RobotId, Box<Result<Reply, String>>, Instant),
    /// A message that breaks the interface (does not parse, claims another sender, carries
    /// too much), with its sending tick when it parsed.
    Foul(RobotId, Option<u64>, String),
    /// An agent's own word on why it stops (its law failed).
    Failed(RobotId, String),
    Joined(RobotId),
    Left(RobotId),
}

/// The agents in their own processes.
pub struct ProcessHost {
    keys: Keys,
    sensors: Vec<zenoh::pubsub::Publisher<'static>>,
    _subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    _token: zenoh::liveliness::LivelinessToken,
    session: zenoh::Session,
    events: Receiver<Event>,
    children: Vec<Child>,
    socket: Option<std::path::PathBuf>,
    fingerprint: u64,
    wire: Wire,
    realtime: bool,
    timeout: Duration,
    /// Real time: how long after the sensors a reply still counts for its tick (half a tick).
    budget: Duration,
    telemetry: Vec<Telemetry>,
    counts: Vec<LinkCounts>,
    /// The newest reply's tick and torques per robot (what a held tick applies).
    torques: Vec<Option<(u64, DVector<f64>)>>,
    /// When each recent tick's sensors went out (for the latency of late replies).
    sent: VecDeque<(u64, Instant)>,
    latency_us: Vec<Vec<f64>>,
    /// Sum of each robot's own step times [µs] (their mean is in the summary).
    step_us: Vec<f64>,
    held: Vec<u64>,
}

fn zenoh_error(what: &str) -> impl Fn(zenoh::Error) -> HostError + '_ {
    move |e| HostError(format!("zenoh: {what}: {e}"))
}

/// What is wrong with a message robot `from` published, if anything: the plant referees
/// every message, as the in-process host checks every law's (an agent of this binary checks
/// its own before it sends; one in another language may not).
fn foul(
    from: RobotId,
    bytes: &[u8],
    encoding: &zenoh::bytes::Encoding,
) -> Option<(Option<u64>, String)> {
    let m: Message = match decode(bytes, encoding, "message") {
        Ok(m) => m,
        Err(e) => return Some((None, format!("it sent {e}"))),
    };
    let limit = crate::control::laws::MESSAGE_PAYLOAD_MAX;
    if m.from != from {
        Some((
            Some(m.sent_tick),
            format!(
                "it sent a message on its key that claims to come from robot {}",
                m.from.0 + 1
            ),
        ))
    } else if m.payload.len() > limit {
        Some((
            Some(m.sent_tick),
            format!(
                "its law's message carries {} numbers, more than the limit of {limit} \
                 (control::laws::MESSAGE_PAYLOAD_MAX)",
                m.payload.len()
            ),
        ))
    } else {
        None
    }
}

/// The plant's subscriptions: every robot's torques, every robot's messages (to referee
/// them) and every agent's liveliness token, into one channel.
fn subscribe(
    session: &zenoh::Session,
    keys: &Keys,
) -> Result<(Vec<zenoh::pubsub::Subscriber<()>>, Receiver<Event>), HostError> {
    let (tx, events) = channel();
    let (k, t) = (keys.clone(), tx.clone());
    let torques = session
        .declare_subscriber(keys.every("torques"))
        .callback(move |sample| {
            if let Some(i) = k.robot_of(sample.key_expr().as_str()) {
                let bytes = sample.payload().to_bytes();
                let reply = decode::<Reply>(&bytes, sample.encoding(), "reply");
                let _ = t.send(Event::Reply(i, Box::new(reply), Instant::now()));
            }
        })
        .wait()
        .map_err(zenoh_error("subscribing to the torques"))?;
    let (k, t) = (keys.clone(), tx.clone());
    let messages = session
        .declare_subscriber(keys.every("message"))
        .callback(move |sample| {
            if let Some(i) = k.robot_of(sample.key_expr().as_str())
                && let Some((tick, why)) = foul(i, &sample.payload().to_bytes(), sample.encoding())
            {
                let _ = t.send(Event::Foul(i, tick, why));
            }
        })
        .wait()
        .map_err(zenoh_error("subscribing to the messages"))?;
    let (k, t) = (keys.clone(), tx.clone());
    let errors = session
        .declare_subscriber(keys.every("error"))
        .callback(move |sample| {
            if let Some(i) = k.robot_of(sample.key_expr().as_str()) {
                let text = String::from_utf8_lossy(&sample.payload().to_bytes()).into_owned();
                let _ = t.send(Event::Failed(i, text));
            }
        })
        .wait()
        .map_err(zenoh_error("subscribing to the agents' errors"))?;
    let k = keys.clone();
    let alive = session
        .liveliness()
        .declare_subscriber(keys.every("alive"))
        .history(true)
        .callback(move |sample| {
            if let Some(i) = k.robot_of(sample.key_expr().as_str()) {
                let _ = tx.send(match sample.kind() {
                    SampleKind::Put => Event::Joined(i),
                    SampleKind::Delete => Event::Left(i),
                });
            }
        })
        .wait()
        .map_err(zenoh_error("watching the agents"))?;
    Ok((vec![torques, messages, errors, alive], events))
}

impl ProcessHost {
    /// Opens the router, starts (or waits for) the agents of `scene`, and returns once every
    /// robot's agent has joined. `telemetry` is the agents' state before their first step.
    pub fn start(
        scene: &Scene,
        opts: &PlantOptions,
        telemetry: Vec<Telemetry>,
    ) -> Result<ProcessHost, HostError> {
        let n = scene.team.n;
        let keys = Keys {
            run: opts.run_id.clone(),
        };
        let (socket, listen) = match opts.launch {
            Launch::Processes => {
                let path = std::env::temp_dir().join(format!("comanip-{}.sock", keys.run));
                let endpoint = format!("unixsock-stream/{}", path.display());
                (Some(path), vec![endpoint])
            }
            Launch::External { .. } => (None, opts.listen.clone()),
        };
        let session = zenoh::open(
            config("router", &listen, &opts.connect, Duration::ZERO).map_err(HostError)?,
        )
        .wait()
        .map_err(zenoh_error("opening the plant's router"))?;
        let (subscribers, events) = subscribe(&session, &keys)?;
        let token = session
            .liveliness()
            .declare_token(keys.plant())
            .wait()
            .map_err(zenoh_error("declaring the plant"))?;
        let sensors = (0..n)
            .map(|i| {
                session
                    .declare_publisher(keys.sensors(RobotId(i)))
                    .congestion_control(CongestionControl::Block)
                    .express(true)
                    .encoding(opts.wire.encoding())
                    .wait()
                    .map_err(zenoh_error("publishing the sensors"))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let mut host = ProcessHost {
            keys,
            sensors,
            _subscribers: subscribers,
            _token: token,
            session,
            events,
            children: vec![],
            socket,
            fingerprint: fingerprint(scene),
            wire: opts.wire,
            realtime: opts.realtime,
            timeout: opts.timeout,
            budget: Duration::from_secs_f64(0.5 * scene.physics.dt_s),
            telemetry,
            counts: vec![LinkCounts::default(); n],
            torques: vec![None; n],
            sent: VecDeque::new(),
            latency_us: vec![vec![]; n],
            step_us: vec![0.0; n],
            held: vec![0; n],
        };
        let wait = match opts.launch {
            Launch::Processes => {
                host.spawn(scene, &listen[0])?;
                Duration::from_secs(60)
            }
            Launch::External { wait } => {
                let wire = match opts.wire {
                    Wire::Postcard => String::new(),
                    w => format!(" --wire {}", w.name()),
                };
                tracing::info!(
                    "waiting up to {:.0} s for {n} agents of run `{}` on {}: start each with \
                     `comanip agent {} --robot I --run-id {} --connect <this endpoint>{wire}`",
                    wait.as_secs_f64(),
                    host.keys.run,
                    listen.join(", "),
                    scene.source,
                    host.keys.run
                );
                wait
            }
        };
        host.wait_for_agents(n, wait)?;
        Ok(host)
    }

    /// One `comanip agent` per robot, from the scene's own file and overrides, in its own
    /// process group (a Ctrl-C at the terminal reaches the plant, which ends them).
    fn spawn(&mut self, scene: &Scene, endpoint: &str) -> Result<(), HostError> {
        use std::os::unix::process::CommandExt;
        let exe = std::env::current_exe()
            .map_err(|e| HostError(format!("finding this program to spawn the agents: {e}")))?;
        if !std::path::Path::new(&scene.source).is_file() {
            return Err(HostError(format!(
                "--agents processes starts each agent from the scene's file, and {} is not a file",
                scene.source
            )));
        }
        for i in 0..scene.team.n {
            let mut cmd = Command::new(&exe);
            cmd.arg("agent")
                .arg(&scene.source)
                .args(["--robot", &(i + 1).to_string()])
                .args(["--run-id", &self.keys.run])
                .args(["--connect", endpoint])
                .args(["--parent-pid", &std::process::id().to_string()])
                .args(["--wire", self.wire.name()]);
            for o in &scene.overrides {
                cmd.arg("--set").arg(o);
            }
            if self.realtime {
                cmd.arg("--realtime");
            }
            let child = cmd
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .process_group(0)
                .spawn()
                .map_err(|e| HostError(format!("spawning robot {}'s agent: {e}", i + 1)))?;
            self.children.push(child);
        }
        Ok(())
    }

    /// Until every robot's liveliness token is up.
    fn wait_for_agents(&mut self, n: usize, wait: Duration) -> Result<(), HostError> {
        let start = Instant::now();
        let mut joined = vec![false; n];
        while joined.iter().any(|j| !j) {
            if let Some(e) = self.exited_child(None) {
                return Err(HostError(format!("{e} before the run started")));
            }
            let left = wait.saturating_sub(start.elapsed());
            if left.is_zero() {
                let missing: Vec<String> = (0..n)
                    .filter(|&i| !joined[i])
                    .map(|i| (i + 1).to_string())
                    .collect();
                return Err(HostError(format!(
                    "robots {} did not join run `{}` within {:.0} s",
                    missing.join(", "),
                    self.keys.run,
                    wait.as_secs_f64()
                )));
            }
            match self
                .events
                .recv_timeout(left.min(Duration::from_millis(20)))
            {
                Ok(Event::Joined(i)) if i.0 < n => joined[i.0] = true,
                Ok(Event::Left(i)) if i.0 < n => joined[i.0] = false,
                _ => {}
            }
        }
        Ok(())
    }

    /// A child that has exited, named with its status (`robot` only, or any).
    fn exited_child(&mut self, robot: Option<usize>) -> Option<String> {
        for (i, c) in self.children.iter_mut().enumerate() {
            if robot.is_some_and(|r| r != i) {
                continue;
            }
            if let Ok(Some(status)) = c.try_wait() {
                return Some(format!("robot {}'s agent process exited ({status})", i + 1));
            }
        }
        None
    }

    /// Takes one event: a reply is kept (newest per robot), a departure is an error.
    fn take(&mut self, event: Event, tick: u64) -> Result<(), HostError> {
        match event {
            // An agent that breaks the interface stops the run, as a law in process does.
            Event::Reply(i, reply, at) => match *reply {
                Ok(r) => self.keep(i, r, at)?,
                Err(e) => {
                    return Err(HostError(format!(
                        "robot {} at tick {tick}: it answered with {e}",
                        i.0 + 1
                    )));
                }
            },
            // Its text names the tick where its law failed, as the in-process host's does, or
            // it is given the plant's.
            Event::Failed(i, text) => {
                let named = text.starts_with(&format!("robot {} at tick ", i.0 + 1));
                return Err(HostError(if named {
                    text
                } else {
                    format!("robot {} at tick {tick}: {text}", i.0 + 1)
                }));
            }
            Event::Foul(i, sent, why) => {
                return Err(HostError(format!(
                    "robot {} at tick {}: {why}",
                    i.0 + 1,
                    sent.unwrap_or(tick)
                )));
            }
            Event::Left(i) => {
                let why = self
                    .exited_child(Some(i.0))
                    .unwrap_or_else(|| format!("robot {}'s agent left", i.0 + 1));
                return Err(self.gone(why, tick));
            }
            Event::Joined(_) => {}
        }
        Ok(())
    }

    /// A reply of robot i that arrived `at`: its latency, and its torques if it is the newest.
    fn keep(&mut self, i: RobotId, r: Reply, at: Instant) -> Result<(), HostError> {
        if r.fingerprint != self.fingerprint {
            return Err(HostError(format!(
                "robot {}'s agent was built from another scene than the plant's (its \
                 fingerprint {:016x}, the plant's {:016x}): start it with the same file \
                 and --set overrides",
                i.0 + 1,
                r.fingerprint,
                self.fingerprint
            )));
        }
        // `sent` holds consecutive ticks: the reply's is at its offset from the oldest.
        let sent = self.sent.front().and_then(|&(oldest, _)| {
            let k = r.tick.checked_sub(oldest)?;
            self.sent.get(k as usize).filter(|(t, _)| *t == r.tick)
        });
        if let Some(&(_, sent)) = sent {
            self.latency_us[i.0].push((at - sent).as_secs_f64() * 1e6);
            self.step_us[i.0] += r.step_us;
        }
        if self.torques[i.0].as_ref().is_none_or(|(t, _)| r.tick > *t) {
            self.torques[i.0] = Some((r.tick, DVector::from_vec(r.torques)));
            self.telemetry[i.0] = r.telemetry;
            self.counts[i.0] = r.counts;
        }
        Ok(())
    }

    /// Whether robot i's newest reply answers `tick`.
    fn answered(&self, i: usize, tick: u64) -> bool {
        self.torques[i].as_ref().is_some_and(|(t, _)| *t == tick)
    }

    /// The error of an agent that left (`why`) at `tick`: the agent's own word if it sent one
    /// as it went (its law failed), which may still be on its way.
    fn gone(&mut self, why: String, tick: u64) -> HostError {
        let deadline = Instant::now() + Duration::from_millis(100);
        while let Ok(e) = self
            .events
            .recv_timeout(deadline.saturating_duration_since(Instant::now()))
        {
            if matches!(e, Event::Failed(..))
                && let Err(said) = self.take(e, tick)
            {
                return said;
            }
        }
        HostError(format!("{why} at tick {tick}"))
    }

    /// Waits until every robot answered `tick`, or `until` (real time), or the timeout.
    fn collect(&mut self, tick: u64, start: Instant) -> Result<(), HostError> {
        let n = self.torques.len();
        let limit = if self.realtime {
            self.budget
        } else {
            self.timeout
        };
        while (0..n).any(|i| !self.answered(i, tick)) {
            let left = limit.saturating_sub(start.elapsed());
            if left.is_zero() {
                if self.realtime {
                    return Ok(());
                }
                let i = (0..n).find(|&i| !self.answered(i, tick)).unwrap_or(0);
                return Err(match self.exited_child(Some(i)) {
                    Some(e) => self.gone(e, tick),
                    None => HostError(format!(
                        "robot {} did not answer tick {tick} within {} ms",
                        i + 1,
                        self.timeout.as_millis()
                    )),
                });
            }
            match self
                .events
                .recv_timeout(left.min(Duration::from_millis(10)))
            {
                Ok(e) => self.take(e, tick)?,
                Err(RecvTimeoutError::Timeout) => {
                    if let Some(e) = self.exited_child(None) {
                        return Err(self.gone(e, tick));
                    }
                }
                Err(RecvTimeoutError::Disconnected) => {
                    return Err(HostError("the plant's subscribers closed".into()));
                }
            }
        }
        Ok(())
    }
}

impl AgentHost for ProcessHost {
    fn step(
        &mut self,
        sensors: &[LocalSensors],
        torques: &mut [DVector<f64>],
    ) -> Result<(), HostError> {
        let tick = sensors.first().map_or(0, |s| s.tick);
        let start = Instant::now();
        self.sent.push_back((tick, start));
        if self.sent.len() > 1000 {
            self.sent.pop_front();
        }
        for (p, s) in self.sensors.iter().zip(sensors) {
            p.put(encode(&ToAgent::Sensors(s.clone()), self.wire))
                .wait()
                .map_err(zenoh_error("publishing the sensors"))?;
        }
        // Replies already waiting (late ones of earlier ticks, in real time) first.
        while let Ok(e) = self.events.try_recv() {
            self.take(e, tick)?;
        }
        self.collect(tick, start)?;
        for (i, out) in torques.iter_mut().enumerate() {
            if !self.answered(i, tick) {
                self.held[i] += 1; // real time: the last torques again (zero at the start)
            }
            match self.torques[i].as_ref() {
                Some((t, tau)) if tau.len() != out.len() => {
                    return Err(HostError(format!(
                        "robot {} at tick {t}: its agent returned {} torques, expected {} (one \
                         per joint of its URDF)",
                        i + 1,
                        tau.len(),
                        out.len()
                    )));
                }
                Some((_, tau)) => out.copy_from(tau),
                None => out.fill(0.0),
            }
        }
        Ok(())
    }

    fn telemetry(&self) -> &[Telemetry] {
        &self.telemetry
    }

    fn message_counts(&self) -> (u64, u64) {
        self.counts
            .iter()
            .fold((0, 0), |(d, l), c| (d + c.delivered, l + c.lost))
    }

    fn transport(&self) -> Option<Vec<TransportStats>> {
        Some(
            (0..self.counts.len())
                .map(|i| TransportStats {
                    robot: i + 1,
                    ticks_held: self.held[i],
                    messages_delivered: self.counts[i].delivered,
                    messages_lost: self.counts[i].lost,
                    messages_late: self.counts[i].late,
                    messages_refused: self.counts[i].refused,
                    agent_step_mean_us: self.step_us[i] / self.latency_us[i].len().max(1) as f64,
                    ..TransportStats::latencies(&self.latency_us[i])
                })
                .collect(),
        )
    }

    fn finish(&mut self) {
        for p in &self.sensors {
            let _ = p.put(encode(&ToAgent::End, self.wire)).wait();
        }
        let deadline = Instant::now() + Duration::from_millis(300);
        while Instant::now() < deadline
            && self
                .children
                .iter_mut()
                .any(|c| matches!(c.try_wait(), Ok(None)))
        {
            std::thread::sleep(Duration::from_millis(5));
        }
        self.end_children();
    }
}

impl ProcessHost {
    /// Kills whatever child is still running and reaps them all: no orphan outlives the run.
    fn end_children(&mut self) {
        for c in &mut self.children {
            if matches!(c.try_wait(), Ok(None)) {
                let _ = c.kill();
            }
            let _ = c.wait();
        }
        self.children.clear();
        if let Some(p) = self.socket.take() {
            let _ = std::fs::remove_file(p);
        }
        let _ = self.session.close().wait();
    }
}

impl Drop for ProcessHost {
    fn drop(&mut self) {
        self.end_children();
    }
}
