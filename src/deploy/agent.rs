//! One robot's controller as a process (`comanip agent`): it builds exactly the agent the
//! in-process run builds for its robot (same belief, same seeds, `setup::agent_of`), hears its
//! own sensors and its graph neighbours' messages only, and answers each tick with its torques.
//!
//! Lock-step (the default): it steps tick k once it has every neighbour message that the
//! in-process bus would deliver at tick k — those sent at k − 1 − `graph.delay_ticks`, but for
//! the ones the loss draw drops ([`message_lost`]) — in sender order, so that the run is the
//! in-process run exactly. Real time (`--realtime`): it steps as soon as its sensors arrive,
//! on whatever messages have come in since its last step (aged by their send tick in the law).

use std::collections::BTreeMap;
use std::sync::mpsc::{Receiver, RecvTimeoutError, channel};
use std::time::Duration;

use zenoh::Wait;
use zenoh::bytes::Encoding;
use zenoh::qos::CongestionControl;
use zenoh::sample::SampleKind;

use super::{Keys, LinkCounts, Reply, ToAgent, Wire, config, decode, encode, fingerprint};
use crate::scene::Scene;
use crate::seeds::message_lost;
use crate::team::{LocalSensors, Message, RobotId};

/// The agent process's settings.
#[derive(Clone, Debug)]
pub struct AgentOptions {
    pub run_id: String,
    /// The plant's (or a router's) endpoints.
    pub connect: Vec<String>,
    /// Endpoints this agent listens on (none by default: it reaches the others through them).
    pub listen: Vec<String>,
    pub realtime: bool,
    /// How long it waits for the plant's first sensors (the plant starts the run once every
    /// robot's agent has joined).
    pub wait_plant: Duration,
    /// How long it waits for the plant between two ticks.
    pub plant_timeout: Duration,
    /// Spawned by the plant (`run --agents processes`): the plant's process id; the agent
    /// exits as soon as it is no longer its parent.
    pub parent: Option<u32>,
    /// How it encodes its messages and replies (it reads either).
    pub wire: Wire,
}

enum Event {
    ToAgent(Result<ToAgent, String>),
    Message(RobotId, Box<Result<Message, String>>),
    PlantLeft,
}

/// An agent process's failure, for its exit message.
#[derive(Debug, thiserror::Error)]
#[error("robot {robot}'s agent: {message}")]
pub struct AgentError {
    pub robot: usize,
    pub message: String,
}

/// Runs robot `robot`'s agent until the plant ends the run (`Ok`) or goes away (`Err`).
pub fn run_agent(scene: &Scene, robot: RobotId, opts: &AgentOptions) -> Result<(), AgentError> {
    let fail = |message: String| AgentError {
        robot: robot.0 + 1,
        message,
    };
    let (mut agent, belief) =
        crate::setup::agent_of(scene, robot).map_err(|e| fail(e.to_string()))?;
    let link = Link::open(robot, &belief.neighbours, opts).map_err(fail)?;
    let outcome = serve(scene, robot, opts, agent.as_mut(), &belief, &link);
    if let Err(why) = &outcome {
        link.report(why); // the plant names it in the run's error
    }
    outcome.map_err(fail)
}

/// The agent's ticks: each step on its sensors and the inbox the lock-step rule gives it,
/// until the plant ends the run (`Ok`) or why it stops (`Err`).
fn serve(
    scene: &Scene,
    robot: RobotId,
    opts: &AgentOptions,
    agent: &mut dyn crate::control::agent::Agent,
    belief: &crate::control::agent::Belief,
    link: &Link,
) -> Result<(), String> {
    let mut inbox = Inbox::new(scene, robot, &belief.neighbours, opts.realtime);
    let fp = fingerprint(scene);
    let mut pending: Option<LocalSensors> = None;
    let mut torques = nalgebra::DVector::zeros(belief.model.ndof());
    let mut started = false;
    loop {
        let wait = if started {
            opts.plant_timeout
        } else {
            opts.wait_plant
        };
        let run = &link.keys.run;
        let event = match next_event(&link.events, wait, opts.parent) {
            Ok(e) => e,
            Err(Silence::Timeout) => {
                return Err(format!(
                    "no word from the plant of run `{run}` for {:.0} s; exiting",
                    wait.as_secs_f64()
                ));
            }
            Err(Silence::Orphaned(p)) => {
                return Err(format!("its plant (process {p}) is gone; exiting"));
            }
            Err(Silence::Closed) => return Err("its subscribers closed".into()),
        };
        match event {
            Event::ToAgent(Ok(ToAgent::Sensors(s))) => {
                started = true;
                pending = Some(s);
            }
            Event::ToAgent(Ok(ToAgent::End)) => return Ok(()),
            Event::ToAgent(Err(e)) => tracing::warn!("robot {}: refused {e}", robot.0 + 1),
            Event::Message(j, m) => inbox.receive(j, *m),
            Event::PlantLeft => {
                return Err(format!("the plant of run `{run}` left; exiting"));
            }
        }
        let Some(s) = pending.as_ref() else {
            continue;
        };
        let Some(messages) = inbox.take_for(s.tick) else {
            continue; // a neighbour's message of this tick is still on its way
        };
        let t0 = std::time::Instant::now();
        let joints = torques.len();
        let message = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            agent.step(s, &messages, &mut torques)
        }))
        .map_err(|p| crate::sim::host::panicked(robot, s.tick, p).0)?;
        crate::sim::host::check_output(robot, s.tick, joints, &torques, &message)
            .map_err(|e| e.0)?;
        let reply = Reply {
            tick: s.tick,
            torques: torques.as_slice().to_vec(),
            telemetry: agent.telemetry(),
            counts: inbox.counts,
            fingerprint: fp,
            step_us: t0.elapsed().as_secs_f64() * 1e6,
        };
        link.send(&message, &reply)?;
        pending = None;
    }
}

/// An agent's Zenoh session: its subscriptions (sensors, neighbours, the plant's token) feeding
/// one channel, its two publishers, its liveliness token.
struct Link {
    keys: Keys,
    robot: RobotId,
    wire: Wire,
    events: Receiver<Event>,
    torques: zenoh::pubsub::Publisher<'static>,
    message: zenoh::pubsub::Publisher<'static>,
    _token: zenoh::liveliness::LivelinessToken,
    _subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    session: zenoh::Session,
}

impl Link {
    fn open(robot: RobotId, neighbours: &[RobotId], opts: &AgentOptions) -> Result<Link, String> {
        let zerr = |what: &'static str| move |e: zenoh::Error| format!("zenoh: {what}: {e}");
        let keys = Keys {
            run: opts.run_id.clone(),
        };
        let session = zenoh::open(config(
            "client",
            &opts.listen,
            &opts.connect,
            opts.wait_plant,
        )?)
        .wait()
        .map_err(zerr("connecting to the plant"))?;
        let (tx, events) = channel();
        let t = tx.clone();
        let mut subscribers = vec![
            session
                .declare_subscriber(keys.sensors(robot))
                .callback(move |s| {
                    let sensors = decode(&s.payload().to_bytes(), s.encoding(), "sensors");
                    let _ = t.send(Event::ToAgent(sensors));
                })
                .wait()
                .map_err(zerr("subscribing to its sensors"))?,
        ];
        for &j in neighbours {
            let t = tx.clone();
            subscribers.push(
                session
                    .declare_subscriber(keys.message(j))
                    .callback(move |s| {
                        let m = decode(&s.payload().to_bytes(), s.encoding(), "message");
                        let _ = t.send(Event::Message(j, Box::new(m)));
                    })
                    .wait()
                    .map_err(zerr("subscribing to a neighbour"))?,
            );
        }
        subscribers.push(
            session
                .liveliness()
                .declare_subscriber(keys.plant())
                .callback(move |s| {
                    if s.kind() == SampleKind::Delete {
                        let _ = tx.send(Event::PlantLeft);
                    }
                })
                .wait()
                .map_err(zerr("watching the plant"))?,
        );
        let publisher = |key: String| {
            session
                .declare_publisher(key)
                .congestion_control(CongestionControl::Block)
                .express(true)
                .encoding(opts.wire.encoding())
                .wait()
        };
        let torques = publisher(keys.torques(robot)).map_err(zerr("publishing its torques"))?;
        let message = publisher(keys.message(robot)).map_err(zerr("publishing its message"))?;
        // Declared last: when the plant sees it, every subscription above is in place.
        let token = session
            .liveliness()
            .declare_token(keys.alive(robot))
            .wait()
            .map_err(zerr("declaring itself"))?;
        Ok(Link {
            keys,
            robot,
            wire: opts.wire,
            events,
            torques,
            message,
            _token: token,
            _subscribers: subscribers,
            session,
        })
    }

    /// Why it stops, to the plant (best effort: it may be gone already).
    fn report(&self, text: &str) {
        let _ = self
            .session
            .put(self.keys.error(self.robot), text.as_bytes().to_vec())
            .encoding(Encoding::TEXT_PLAIN)
            .congestion_control(CongestionControl::Block)
            .wait();
    }

    /// This tick's message to the neighbours, then the reply to the plant.
    fn send(&self, message: &Message, reply: &Reply) -> Result<(), String> {
        let zerr = |what: &'static str| move |e: zenoh::Error| format!("zenoh: {what}: {e}");
        self.message
            .put(encode(message, self.wire))
            .wait()
            .map_err(zerr("sending its message"))?;
        self.torques
            .put(encode(reply, self.wire))
            .wait()
            .map_err(zerr("sending its torques"))
    }
}

/// Why no event came.
enum Silence {
    Timeout,
    /// The plant that spawned it is no longer its parent (it died).
    Orphaned(u32),
    Closed,
}

/// The next event within `wait`, checking every 50 ms that the plant that spawned this agent
/// is still its parent.
fn next_event(rx: &Receiver<Event>, wait: Duration, parent: Option<u32>) -> Result<Event, Silence> {
    let start = std::time::Instant::now();
    loop {
        if let Some(p) = parent
            && std::os::unix::process::parent_id() != p
        {
            return Err(Silence::Orphaned(p));
        }
        let left = wait.saturating_sub(start.elapsed());
        if left.is_zero() {
            return Err(Silence::Timeout);
        }
        match rx.recv_timeout(left.min(Duration::from_millis(50))) {
            Ok(e) => return Ok(e),
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => return Err(Silence::Closed),
        }
    }
}

/// The neighbours' messages, kept until the tick that reads them.
struct Inbox {
    me: RobotId,
    /// Sorted: the in-process bus delivers in sender order.
    neighbours: Vec<RobotId>,
    delay: u64,
    loss: f64,
    seed: u64,
    realtime: bool,
    /// (sent tick, sender) → message.
    held: BTreeMap<(u64, RobotId), Message>,
    /// The newest sending tick heard from each neighbour (real time: what is late).
    newest: BTreeMap<RobotId, u64>,
    counts: LinkCounts,
}

impl Inbox {
    fn new(scene: &Scene, me: RobotId, neighbours: &[RobotId], realtime: bool) -> Inbox {
        let mut neighbours = neighbours.to_vec();
        neighbours.sort();
        Inbox {
            me,
            neighbours,
            delay: scene.graph.delay_ticks as u64,
            loss: scene.graph.loss_probability,
            seed: scene.seed,
            realtime,
            held: BTreeMap::new(),
            newest: BTreeMap::new(),
            counts: LinkCounts::default(),
        }
    }

    /// A message from neighbour `from`: refused if it does not parse or names another sender,
    /// dropped if the loss draw says so.
    fn receive(&mut self, from: RobotId, m: Result<Message, String>) {
        match m {
            Ok(m) if m.from == from => {
                let newest = self.newest.entry(from).or_insert(m.sent_tick);
                *newest = (*newest).max(m.sent_tick);
                if message_lost(self.seed, from.0, self.me.0, m.sent_tick, self.loss) {
                    self.counts.lost += 1;
                } else {
                    self.held.insert((m.sent_tick, from), m);
                }
            }
            Ok(m) => {
                self.counts.refused += 1;
                tracing::warn!(
                    "robot {}: refused a message on robot {}'s key that claims to come from robot {}",
                    self.me.0 + 1,
                    from.0 + 1,
                    m.from.0 + 1
                );
            }
            Err(e) => {
                self.counts.refused += 1;
                tracing::warn!(
                    "robot {}: refused {e} from robot {}",
                    self.me.0 + 1,
                    from.0 + 1
                );
            }
        }
    }

    /// The inbox of `tick`, or `None` (lock-step) while one of its messages is missing.
    fn take_for(&mut self, tick: u64) -> Option<Vec<Message>> {
        // What the in-process bus delivers at `tick`: the messages sent at tick − 1 − delay.
        let due = tick.checked_sub(1 + self.delay);
        if self.realtime {
            if let Some(t) = due {
                let late = self.neighbours.iter().filter(|&&j| {
                    self.newest.get(&j).is_none_or(|&s| s < t)
                        && !message_lost(self.seed, j.0, self.me.0, t, self.loss)
                });
                self.counts.late += late.count() as u64;
            }
            let all: Vec<Message> = std::mem::take(&mut self.held).into_values().collect();
            self.counts.delivered += all.len() as u64;
            return Some(all);
        }
        let Some(t) = due else {
            return Some(vec![]);
        };
        let expected = |j: &RobotId| !message_lost(self.seed, j.0, self.me.0, t, self.loss);
        if !self
            .neighbours
            .iter()
            .filter(|j| expected(j))
            .all(|&j| self.held.contains_key(&(t, j)))
        {
            return None;
        }
        let messages: Vec<Message> = self
            .neighbours
            .iter()
            .filter_map(|&j| self.held.remove(&(t, j)))
            .collect();
        self.held.retain(|&(s, _), _| s > t);
        self.counts.delivered += messages.len() as u64;
        Some(messages)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{Iso3, Vec6};

    fn msg(from: usize, tick: u64) -> Message {
        Message {
            from: RobotId(from),
            sent_tick: tick,
            pose: Iso3::identity(),
            twist: Vec6::zeros(),
            human_wrench: None,
            consensus_first_stage: None,
            chi_v: None,
            chi_valid_tick: tick,
            wrench_sums: Default::default(),
            payload: vec![],
        }
    }

    fn inbox(delay: usize, loss: f64, realtime: bool) -> Inbox {
        let mut scene = Scene::default();
        scene.graph.delay_ticks = delay;
        scene.graph.loss_probability = loss;
        Inbox::new(&scene, RobotId(1), &[RobotId(2), RobotId(0)], realtime)
    }

    /// A message that does not parse, or that names another sender than its key's robot, is
    /// refused and counted; the tick it was for still waits for the real one.
    #[test]
    fn forged_and_garbled_messages_are_refused() {
        let mut b = inbox(0, 0.0, false);
        b.receive(RobotId(0), Ok(msg(2, 0))); // on robot 1's key, claiming robot 3
        b.receive(RobotId(2), Err("a message that does not parse".into()));
        assert_eq!(b.counts.refused, 2);
        assert!(
            b.take_for(1).is_none(),
            "tick 1 still needs both neighbours' tick-0 messages"
        );
        b.receive(RobotId(2), Ok(msg(2, 0)));
        b.receive(RobotId(0), Ok(msg(0, 0)));
        let got = b.take_for(1).expect("both are in");
        let from: Vec<usize> = got.iter().map(|m| m.from.0).collect();
        assert_eq!(from, vec![0, 2], "in sender order, as the bus delivers");
        assert_eq!(b.counts.delivered, 2);
    }

    /// Lock-step with a delay: tick k reads the messages sent at k − 1 − d, and nothing before
    /// tick 1 + d; a message the loss draw drops is not waited for.
    #[test]
    fn lock_step_reads_the_messages_the_bus_would_deliver() {
        let mut b = inbox(2, 0.0, false);
        assert_eq!(b.take_for(0).map(|v| v.len()), Some(0));
        assert_eq!(b.take_for(2).map(|v| v.len()), Some(0));
        b.receive(RobotId(0), Ok(msg(0, 0)));
        assert!(b.take_for(3).is_none());
        b.receive(RobotId(2), Ok(msg(2, 0)));
        assert_eq!(b.take_for(3).map(|v| v.len()), Some(2));
        // With losses: the ticks at which robot 1's message to robot 2 is dropped need only
        // robot 3's.
        let mut b = inbox(0, 0.5, false);
        let t = (0..100)
            .find(|&t| message_lost(b.seed, 0, 1, t, 0.5) && !message_lost(b.seed, 2, 1, t, 0.5))
            .unwrap();
        b.receive(RobotId(0), Ok(msg(0, t)));
        assert_eq!(b.counts.lost, 1);
        b.receive(RobotId(2), Ok(msg(2, t)));
        assert_eq!(b.take_for(t + 1).map(|v| v.len()), Some(1));
    }

    /// Real time: the agent steps on whatever came in, and counts a neighbour whose due
    /// message had not arrived as late.
    #[test]
    fn real_time_takes_what_came_and_counts_the_late() {
        let mut b = inbox(0, 0.0, true);
        b.receive(RobotId(0), Ok(msg(0, 4)));
        let got = b.take_for(5).unwrap();
        assert_eq!(got.len(), 1);
        assert_eq!(
            b.counts.late, 1,
            "robot 3's tick-4 message was due at tick 5"
        );
        assert_eq!(b.take_for(6).unwrap().len(), 0);
        assert_eq!(b.counts.late, 3);
    }

    #[test]
    fn keys_name_their_robot() {
        let k = Keys { run: "r1".into() };
        assert_eq!(k.torques(RobotId(2)), "comanip/r1/robot/3/torques");
        assert_eq!(k.robot_of(&k.message(RobotId(0))), Some(RobotId(0)));
        assert_eq!(k.robot_of("comanip/r2/robot/1/message"), None);
        assert_eq!(k.robot_of("comanip/r1/robot/0/message"), None);
    }
}
