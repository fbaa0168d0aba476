//! Where the agents run: beside the world in this process, stepped one after the other with
//! the in-memory [`Bus`] between them ([`InProcess`]), or each in its own process behind a
//! transport (`deploy`). The tick sees only this interface: sensors in, torques out, and
//! what the agents estimated (for the plots; never fed back).

use nalgebra::DVector;

use crate::control::agent::{Agent, Telemetry};
use crate::control::bus::Bus;
use crate::control::laws::MESSAGE_PAYLOAD_MAX;
use crate::team::{LocalSensors, Message, RobotId};

/// A tick the agents could not complete (an agent process died or did not answer).
#[derive(Clone, Debug, thiserror::Error)]
#[error("{0}")]
pub struct HostError(pub String);

/// What a robot's law returned at a tick, checked: one torque per joint of its robot and a
/// message within [`MESSAGE_PAYLOAD_MAX`]. (Non-finite torques are the tick's own check,
/// `health::non_finite_torque`, wherever the agents run.)
pub fn check_output(
    robot: RobotId,
    tick: u64,
    joints: usize,
    torques: &DVector<f64>,
    message: &Message,
) -> Result<(), HostError> {
    let at = || format!("robot {} at tick {tick}", robot.0 + 1);
    if torques.len() != joints {
        return Err(HostError(format!(
            "{}: its law returned {} torques, expected {joints} (one per joint of its URDF)",
            at(),
            torques.len()
        )));
    }
    if message.payload.len() > MESSAGE_PAYLOAD_MAX {
        return Err(HostError(format!(
            "{}: its law's message carries {} numbers, more than the limit of \
             {MESSAGE_PAYLOAD_MAX} (control::laws::MESSAGE_PAYLOAD_MAX)",
            at(),
            message.payload.len()
        )));
    }
    Ok(())
}

/// A law's step that panicked, as the run's error: the robot, the tick and the panic's text
/// (a [`LawFailure`](crate::control::laws::LawFailure)'s own text as it is).
pub fn panicked(robot: RobotId, tick: u64, panic: Box<dyn std::any::Any + Send>) -> HostError {
    if let Some(crate::control::laws::LawFailure(text)) = panic.downcast_ref() {
        return HostError(format!("robot {} at tick {tick}: {text}", robot.0 + 1));
    }
    let text = panic
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| panic.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "(no message)".into());
    HostError(format!(
        "robot {} at tick {tick}: its law panicked: {text}",
        robot.0 + 1
    ))
}

/// The agents of a run, wherever they are.
pub trait AgentHost: Send {
    /// Every robot's joint torques for this tick into `torques` (`sensors[i]` and
    /// `torques[i]`, of its DOF, are robot i's).
    fn step(
        &mut self,
        sensors: &[LocalSensors],
        torques: &mut [DVector<f64>],
    ) -> Result<(), HostError>;

    /// Sends this tick's messages along the graph (the tick's `bus` phase; agents in their
    /// own processes send their own).
    fn exchange(&mut self) {}

    /// Every robot's estimates after its latest step.
    fn telemetry(&self) -> &[Telemetry];

    /// Messages delivered along the graph so far, and lost (`graph.loss_probability`).
    fn message_counts(&self) -> (u64, u64);

    /// Per robot, how its link to the plant and its neighbours went (agents in their own
    /// processes only).
    fn transport(&self) -> Option<Vec<TransportStats>> {
        None
    }

    /// The run is over (completed, failed or interrupted): let the agents go.
    fn finish(&mut self) {}
}

/// One robot's link, over a run with agents in their own processes (`summary.json`'s
/// `transport`).
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct TransportStats {
    /// The robot, 1-based.
    pub robot: usize,
    /// Time from the plant publishing a tick's sensors to its receiving the robot's torques
    /// for that tick [µs]: median, 99th percentile, maximum.
    pub torque_latency_p50_us: f64,
    pub torque_latency_p99_us: f64,
    pub torque_latency_max_us: f64,
    /// The agent's own step, mean over the ticks [µs]: the latency's rest is transport.
    pub agent_step_mean_us: f64,
    /// Real time: ticks at which its torques were not in within half a tick, so the last
    /// ones were applied again (zero-order hold).
    pub ticks_held: u64,
    /// Neighbour messages it stepped on; dropped by the loss draw; (real time) not yet
    /// arrived when the in-process bus would have delivered them; refused (not parsing, or
    /// claiming another sender than their key's robot).
    pub messages_delivered: u64,
    pub messages_lost: u64,
    pub messages_late: u64,
    pub messages_refused: u64,
}

impl TransportStats {
    /// The latency figures of `samples_us` (the rest zero).
    pub fn latencies(samples_us: &[f64]) -> TransportStats {
        let mut v = samples_us.to_vec();
        v.sort_by(f64::total_cmp);
        let pct = |p: f64| crate::math::nearest_rank(&v, p).unwrap_or(0.0);
        TransportStats {
            torque_latency_p50_us: pct(0.5),
            torque_latency_p99_us: pct(0.99),
            torque_latency_max_us: v.last().copied().unwrap_or(0.0),
            ..TransportStats::default()
        }
    }
}

/// The agents in this process, with the bus between them.
pub struct InProcess {
    agents: Vec<Box<dyn Agent>>,
    bus: Bus,
    outgoing: Vec<Message>,
    telemetry: Vec<Telemetry>,
}

impl InProcess {
    pub fn new(agents: Vec<Box<dyn Agent>>, bus: Bus) -> InProcess {
        InProcess {
            telemetry: agents.iter().map(|a| a.telemetry()).collect(),
            outgoing: Vec::with_capacity(agents.len()),
            agents,
            bus,
        }
    }
}

impl AgentHost for InProcess {
    fn step(
        &mut self,
        sensors: &[LocalSensors],
        torques: &mut [DVector<f64>],
    ) -> Result<(), HostError> {
        self.outgoing.clear();
        for (i, agent) in self.agents.iter_mut().enumerate() {
            let (robot, joints, tick) = (RobotId(i), torques[i].len(), sensors[i].tick);
            let inbox = self.bus.inbox(robot);
            // A law's panic stops the run as failed, with its recording and summary written.
            let message = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                agent.step(&sensors[i], inbox, &mut torques[i])
            }))
            .map_err(|p| panicked(robot, tick, p))?;
            check_output(robot, tick, joints, &torques[i], &message)?;
            self.outgoing.push(message);
            self.telemetry[i] = agent.telemetry();
        }
        Ok(())
    }

    fn exchange(&mut self) {
        self.bus.exchange(&self.outgoing);
    }

    fn telemetry(&self) -> &[Telemetry] {
        &self.telemetry
    }

    fn message_counts(&self) -> (u64, u64) {
        (self.bus.delivered, self.bus.lost)
    }
}
