//! The simulation: the world, the robots' agents, the bus between them and the optional
//! analytic comparison, advanced one tick at a time by [`Simulation::tick`].
//!
//! One tick (1 ms by default) is, in order, each phase timed:
//!
//! ```text
//! sensors  = world.sense(i)                 for every robot i       (sense)
//! τ_i, m_i = agent_i.step(sensors_i, inbox_i)                       (agents)
//! bus.exchange(m)            delivered along the graph, later ticks (bus)
//! seen     = the truth of the state the sensors saw, kept           (truth; plots only)
//! stop if some τ_i is non-finite
//! τ_i saturated at the URDF limits                                  (actuate)
//! world.apply_human()        the scripted spring-damper (3)         (human)
//! world.step(τ)              one rapier or analytic step            (physics)
//! ```
//!
//! The run loop (`run`, above) computes the tick's [`signals`] (the estimates against what the
//! sensors saw, the step's truth), records them, feeds the summary and checks the state for
//! divergence ([`health`]); the tests step the same function.

pub mod centralized;
pub mod compare;
pub mod health;
pub mod host;
pub mod signals;
pub mod summary;

use std::time::{Duration, Instant};

use nalgebra::DVector;

use crate::control::agent::Agent;
use crate::control::bus::Bus;
use crate::math::{Vec3, Vec6};
use crate::scene::{Scene, SceneError};
use crate::setup;
use crate::team::{LocalSensors, RobotId};
use crate::world::World;
use compare::{CompareTick, Comparison};
use host::{AgentHost, HostError, InProcess};

/// The tick's phases, in order, each timed (`summary.json`'s `phase_us_per_tick`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    Sense,
    Agents,
    Bus,
    Truth,
    Actuate,
    Human,
    Physics,
    /// The analytic reference of `comanip compare` (and the tests' observer).
    Compare,
}

impl Phase {
    /// How many phases a tick has.
    pub const COUNT: usize = 8;
}

// The last phase closes the count (a phase added at the end must raise it).
const _: () = assert!(Phase::Compare as usize + 1 == Phase::COUNT);

/// The truth of the state the agents' sensors saw this tick (before the step).
#[derive(Clone, Debug)]
pub struct Seen {
    /// Simulated time of that state [s].
    pub time_s: f64,
    /// The object's human grasp point Σ_h: position [m] and velocity [m/s], world.
    pub p_h: Vec3,
    pub v_h: Vec3,
    /// ‖f_h‖ of the human force applied during the previous step [N].
    pub human_force_norm: f64,
    /// The human's true π_h = [d; k; K p_h,d] at `time_s`.
    pub pi_true: [f64; 9],
    /// What each grasp and the human applied on the object in the step before that state
    /// (about Σ_h, world [N; N·m]): what the sensors read.
    pub grasp_wrenches: Vec<Vec6>,
    pub human_wrench: Vec6,
}

/// What one tick did, for the recorders and the summary.
#[derive(Clone, Debug)]
pub struct TickReport {
    /// The tick's index (0-based; the world is at tick `index + 1` after it).
    pub index: u64,
    /// ‖τ_i‖ after saturation, and whether some joint of robot i was saturated.
    pub torque_norms: Vec<f64>,
    pub saturated: Vec<bool>,
    /// The analytic comparison of this tick (`comanip compare`).
    pub compare: Option<CompareTick>,
    /// The physics step's own failure (a non-finite state, named); the tick is still reported
    /// so that the recording shows it.
    pub step_error: Option<String>,
    /// Wall time of each [`Phase`], indexed by `Phase as usize`.
    pub phases: [Duration; Phase::COUNT],
}

/// A tick that could not be completed.
#[derive(Clone, Debug, thiserror::Error)]
pub enum TickError {
    /// A controller returned a non-finite torque: the world is not actuated with it.
    #[error("{0}")]
    NonFiniteTorque(String),
    /// The agents did not answer (an agent process died or stopped answering).
    #[error(transparent)]
    Agents(#[from] HostError),
}

/// A simulation that could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error(transparent)]
    Host(#[from] HostError),
}

pub struct Simulation {
    pub world: World,
    /// The agents, in this process or in their own.
    pub host: Box<dyn AgentHost>,
    /// The leader's index (0-based).
    pub leader: usize,
    comparison: Option<Comparison>,
    human_enabled: bool,
    /// The truth of the state the sensors saw this tick, kept for [`Simulation::seen`].
    seen: Seen,
    /// Room reused each tick, so that the control side of a tick allocates nothing: every
    /// robot's sensors, its torques (saturated in place by the actuation) and whether a joint
    /// of it saturated.
    sensors: Vec<LocalSensors>,
    torques: Vec<DVector<f64>>,
    saturated: Vec<bool>,
}

impl Simulation {
    /// The scene's world, agents and bus; with `compare`, the analytic reference evaluated at
    /// every tick.
    pub fn new(scene: &Scene, compare: bool) -> Result<Simulation, SceneError> {
        Simulation::with_host(scene, compare, |agents, bus| {
            Ok(Box::new(InProcess::new(agents, bus)))
        })
        .map_err(|e| match e {
            SimError::Scene(e) => e,
            // (in this process the agents always answer)
            SimError::Host(e) => SceneError::new(&scene.source, "<agents>", e.0),
        })
    }

    /// [`Simulation::new`] with the agents hosted by `host`, which is given the agents and
    /// the bus the scene sets up (an out-of-process host keeps only what it needs of them).
    pub fn with_host(
        scene: &Scene,
        compare: bool,
        host: impl FnOnce(Vec<Box<dyn Agent>>, Bus) -> Result<Box<dyn AgentHost>, HostError>,
    ) -> Result<Simulation, SimError> {
        let setup::Setup {
            world,
            agents,
            bus,
            leader,
        } = setup::build(scene)?;
        let comparison = compare.then(Comparison::new);
        let n = world.robots();
        let seen = Seen {
            time_s: 0.0,
            p_h: Vec3::zeros(),
            v_h: Vec3::zeros(),
            human_force_norm: 0.0,
            pi_true: [0.0; 9],
            grasp_wrenches: vec![Vec6::zeros(); n],
            human_wrench: Vec6::zeros(),
        };
        // The centralized baseline replaces the agents: one controller for the whole team.
        let host = if scene.team.law == crate::control::laws::CENTRALIZED {
            Box::new(
                centralized::Centralized::new(
                    scene,
                    &world.model().team,
                    &world.state().chain.q,
                    &world.model().human,
                    leader.0,
                )
                .map_err(|e| SceneError::new(&scene.source, "laws.centralized", e))?,
            )
        } else {
            host(agents, bus)?
        };
        Ok(Simulation {
            seen,
            sensors: (0..n).map(|i| world.sense(RobotId(i))).collect(),
            torques: (0..n)
                .map(|i| DVector::zeros(world.model().team.model(i).ndof()))
                .collect(),
            saturated: vec![false; n],
            host,
            world,
            leader: leader.0,
            comparison,
            human_enabled: scene.human.enabled,
        })
    }

    /// The analytic comparison, when on.
    pub fn comparison(&self) -> Option<&Comparison> {
        self.comparison.as_ref()
    }

    /// One tick: the phases of the module doc, in order.
    pub fn tick(&mut self) -> Result<TickReport, TickError> {
        self.tick_observed(|_, _| {})
    }

    /// [`Simulation::tick`], calling `before_physics(world, applied torques)` right before
    /// the physics step (tests compare the analytic solution at that state).
    pub fn tick_observed(
        &mut self,
        mut before_physics: impl FnMut(&World, &[DVector<f64>]),
    ) -> Result<TickReport, TickError> {
        let mut clock = PhaseClock::start(Phase::Sense);
        let index = self.world.tick();
        for (i, s) in self.sensors.iter_mut().enumerate() {
            self.world.sense_into(RobotId(i), s);
        }
        clock.enter(Phase::Agents);
        let result = self.host.step(&self.sensors, &mut self.torques);
        if let Err(e) = result {
            clock.finish();
            return Err(TickError::Agents(e));
        }
        clock.enter(Phase::Bus);
        self.host.exchange();
        clock.enter(Phase::Truth);
        self.keep_seen();
        clock.enter(Phase::Actuate);
        if let Some(e) = health::non_finite_torque(&self.world, &self.torques) {
            clock.finish();
            return Err(TickError::NonFiniteTorque(e));
        }
        self.actuate();
        clock.enter(Phase::Human);
        self.world.apply_human();
        clock.enter(Phase::Compare);
        if let Some(c) = self.comparison.as_mut() {
            c.before_step(&self.world, &self.torques);
        }
        before_physics(&self.world, &self.torques);
        clock.enter(Phase::Physics);
        let step_error = self.world.step(&self.torques).err().map(|e| e.to_string());
        clock.enter(Phase::Compare);
        let compare = self.comparison.as_mut().map(|c| c.after_step(&self.world));
        Ok(TickReport {
            index,
            torque_norms: self.torques.iter().map(|t| t.norm()).collect(),
            saturated: self.saturated.clone(),
            compare,
            step_error,
            phases: clock.finish(),
        })
    }

    /// Saturates the torques at the URDF limits, noting whether a joint of robot i was.
    fn actuate(&mut self) {
        let model = self.world.model();
        for (i, tau) in self.torques.iter_mut().enumerate() {
            self.saturated[i] = model.saturate(i, tau) > 0;
        }
    }

    /// The truth of the state the agents' sensors saw this tick (before its step).
    pub fn seen(&self) -> &Seen {
        &self.seen
    }

    /// Keeps the truth of the state the sensors saw, for the signals computed after the step
    /// (in place: no allocation).
    fn keep_seen(&mut self) {
        let w = &self.world;
        let state = w.state();
        let s = &mut self.seen;
        s.time_s = w.time_s();
        (s.p_h, s.v_h) = w.human_point();
        s.human_force_norm = if self.human_enabled {
            state.human_wrench.fixed_rows::<3>(0).norm()
        } else {
            0.0
        };
        s.pi_true = w.model().human.parameters(s.time_s);
        s.grasp_wrenches.clone_from(&state.grasp_wrenches);
        s.human_wrench = state.human_wrench;
    }
}

thread_local! {
    /// The tick phase this thread is in (`None` outside a tick), see [`phase_now`].
    static PHASE_NOW: std::cell::Cell<Option<Phase>> = const { std::cell::Cell::new(None) };
}

/// The tick phase the calling thread is in, `None` outside [`Simulation::tick`]: for a
/// profiler or a counting allocator to attribute its samples (tests/allocations.rs).
pub fn phase_now() -> Option<Phase> {
    PHASE_NOW.with(|p| p.get())
}

/// Accumulates the wall time of each phase of one tick, and marks the phase in progress.
struct PhaseClock {
    current: Phase,
    last: Instant,
    phases: [Duration; Phase::COUNT],
}

impl PhaseClock {
    fn start(first: Phase) -> PhaseClock {
        PHASE_NOW.with(|p| p.set(Some(first)));
        PhaseClock {
            current: first,
            last: Instant::now(),
            phases: [Duration::ZERO; Phase::COUNT],
        }
    }

    /// Ends the current phase (adding its time) and begins `next`.
    fn enter(&mut self, next: Phase) {
        let now = Instant::now();
        self.phases[self.current as usize] += now - self.last;
        self.last = now;
        self.current = next;
        PHASE_NOW.with(|p| p.set(Some(next)));
    }

    /// Ends the current phase and the tick: the time of each phase.
    fn finish(mut self) -> [Duration; Phase::COUNT] {
        self.enter(self.current);
        PHASE_NOW.with(|p| p.set(None));
        self.phases
    }
}
