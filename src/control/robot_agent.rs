//! One robot's controller as in Fig. 3: every robot runs the wrench observer (28)–(38); the
//! leader publishes χ_v (from its shared-control layer (8)–(25), or x_v = x_r,d), followers
//! estimate it with the observer (39); the low-level law is `hold`, `track` (stand-ins) or
//! the adaptive law (41)–(47).
//!
//! The trajectory observer keeps the latest χ̂ heard from each neighbour (a lost message leaves
//! the previous one in use); the wrench consensus uses only the messages received this tick,
//! each against this robot's own estimate of the tick it was sent (see
//! [`HumanWrenchConsensus::update`](super::wrench_observer::HumanWrenchConsensus::update)).

use nalgebra::DVector;

use super::adaptive::{AdaptiveGains, AdaptiveLaw, NeighbourState};
use super::agent::{Agent, Belief, LocalSensors, Message, Oracle, Telemetry};
use super::hold::{HoldGains, HoldLaw};
use super::network::HumanWrenchSum;
use super::reference::{Reference, TrajectorySpec};
use super::shared_control::{SharedControl, SharedControlGains};
use super::tracking::TrackingLaw;
use super::trajectory_observer::{
    Chi, FollowerObserver, FollowerObserverGains, LeaderLog, TrajectoryObserver, predict,
};
use super::wrench_observer::{WrenchObserver, WrenchObserverGains};
use crate::math::Vec6;
use crate::model::kinematics::{FrameState, Kinematics};

/// How many past ticks of its own estimate a robot keeps: messages older than that (a delay
/// above 255 ticks) are not used by the consensus.
const OWN_HISTORY: usize = 256;

enum Role {
    Leader {
        reference: Reference,
        /// The shared-control layer (8)–(25); `None`: x_v = x_r,d.
        shared: Option<Box<SharedControl>>,
    },
    Follower {
        estimate: FollowerEstimate,
    },
}

/// h_int,i^d of (41), the internal wrench each robot regulates its own to [N; N·m, at Σ_h]:
/// zero, as in the paper's study. The internal wrenches of a team sum to zero, so a nonzero
/// target would be a set of per-robot wrenches that does too, not one team-wide constant.
const INTERNAL_WRENCH_DESIRED: crate::math::Vec6 =
    crate::math::Vec6::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0);

crate::choice! {
    /// The low-level law every robot runs (`team.low_level`): hold its initial configuration,
    /// track x_v in joint space, or the adaptive law (41)–(47).
    pub enum LowLevelLaw {
        Hold = "hold",
        Track = "track",
        Adaptive = "adaptive",
    }
}

crate::choice! {
    /// What the leader publishes as χ_v (`team.leader_layer`): the virtual object of the
    /// shared-control layer (8)–(25), or x_v = x_r,d.
    pub enum LeaderLayer {
        SharedControl = "shared_control",
        Reference = "reference",
    }
}

/// How a follower estimates χ_v (`gains.follower_observer`).
enum FollowerEstimate {
    /// The paper's finite-time observer (39).
    FiniteTime(TrajectoryObserver),
    /// The synchronised relay: the team's common reference from the log (`RobotAgent::log`).
    Relay,
}

/// The low-level law.
enum LowLevel {
    Hold(HoldLaw),
    Track(TrackingLaw),
    Adaptive(Box<AdaptiveLaw>),
}

/// What every robot's controller is configured with: the scene's choices and each block's
/// own gains (the same for every robot).
#[derive(Clone, Debug)]
pub struct AgentParams {
    pub low_level: LowLevelLaw,
    pub leader_layer: LeaderLayer,
    /// x_r,d.
    pub trajectory: TrajectorySpec,
    pub hold: HoldGains,
    pub wrench: WrenchObserverGains,
    pub follower: FollowerObserverGains,
    pub adaptive: AdaptiveGains,
    /// The leader's shared-control layer.
    pub leader: SharedControlGains,
}

pub struct RobotAgent {
    belief: Belief,
    low_level: LowLevel,
    wrench: WrenchObserver,
    role: Role,
    /// Latest ^jχ̂_v heard from each neighbour with the tick it is valid at (index into
    /// belief.neighbours).
    heard_chi: Vec<Option<(u64, Chi)>>,
    /// With `gains.follower_observer = "relay"`: the leader's χ_v by leader tick, from which
    /// every robot, the leader included, takes the team's common reference.
    log: Option<LeaderLog>,
    /// Latest pose `[p; rotation vector]` and twist heard from each neighbour.
    heard_state: Vec<Option<NeighbourState>>,
    /// `leader_layer = "reference"`: x_v = x_r,d, known to every robot.
    track_reference: Option<Reference>,
    /// `gains.leader_true_human_force` (a diagnostic): the leader reads the scripted human.
    oracle_human: Option<crate::model::human::HumanModel>,
    /// This robot's own past consensus stages [x₁, x₂] by tick, newest last (for
    /// like-with-like consensus).
    own_history: std::collections::VecDeque<(u64, [Vec6; 2])>,
    telemetry: Telemetry,
    /// Room reused each tick: the kinematic pass at (q, q̇) and Σ_h on it, the consensus
    /// pairs of the inbox, the neighbours' states, the followers' χ̂.
    kinematics: Kinematics,
    frame: FrameState,
    pairs: Vec<([Vec6; 2], [Vec6; 2])>,
    neighbour_states: Vec<NeighbourState>,
    followers: Vec<Chi>,
    /// The χ its low level tracked at its last step.
    target: Chi,
}

impl RobotAgent {
    /// The χ = [x, ẋ, ẍ] of Σ_h its low level tracked at its last step: the team's common
    /// reference (the relay's), this robot's χ_v or ^iχ̂_v, or x_r,d. A law that replaces the
    /// paper's low level and keeps its upper layer tracks this (examples/impedance).
    pub fn target(&self) -> Chi {
        self.target
    }

    /// Robot `belief.id`'s controller, from its parameters and its belief only; `oracle`
    /// carries what a diagnostic lets it read of the truth.
    pub fn new(params: &AgentParams, belief: Belief, oracle: Oracle) -> Self {
        let hold = HoldLaw::new(&belief, &params.hold.kp, &params.hold.kd);
        let mut wrench = WrenchObserver::new(
            belief.object.clone(),
            belief.gravity,
            &params.wrench,
            belief.team_size,
        );
        if params.wrench.human_wrench_sum == HumanWrenchSum::Tree {
            wrench = wrench.with_tree(belief.sum_tree.clone());
        }
        let initial = belief
            .operational_frame(&belief.q_initial, &vec![0.0; belief.model.ndof()])
            .pose;
        let reference = Reference::from_spec(&params.trajectory, &initial);
        // What the leader publishes at t = 0, which every robot can compute: x_r,d(0) when the
        // leader publishes the reference, the object's pose at rest when it runs the virtual
        // object. Followers start from it; the relay's log holds it as χ_v of tick 0.
        let start = if params.leader_layer == LeaderLayer::Reference {
            reference.chi(0.0)
        } else {
            [
                crate::math::pose_vector(&initial),
                crate::math::Vec6::zeros(),
                crate::math::Vec6::zeros(),
            ]
        };
        let low_level = match params.low_level {
            LowLevelLaw::Track => LowLevel::Track(TrackingLaw::new(&belief)),
            LowLevelLaw::Adaptive => {
                LowLevel::Adaptive(Box::new(AdaptiveLaw::new(&params.adaptive, &belief)))
            }
            LowLevelLaw::Hold => LowLevel::Hold(hold),
        };
        let role = if belief.is_leader {
            let shared = (params.leader_layer == LeaderLayer::SharedControl).then(|| {
                let x0 = crate::math::pose_vector(&initial);
                let prior = belief.human_prior.unwrap_or_default();
                Box::new(SharedControl::new(
                    &params.leader,
                    belief.dt_s,
                    prior,
                    reference.clone(),
                    x0,
                    oracle.lqt_human.clone(),
                ))
            });
            Role::Leader { reference, shared }
        } else {
            let f = &params.follower;
            Role::Follower {
                estimate: match f.follower_observer {
                    FollowerObserver::Relay => FollowerEstimate::Relay,
                    FollowerObserver::FiniteTime => FollowerEstimate::FiniteTime(
                        TrajectoryObserver::new(f.mu1, f.mu2, f.observer_bandwidth, start),
                    ),
                },
            }
        };
        let k = belief.neighbours.len();
        let n = belief.model.ndof();
        RobotAgent {
            kinematics: Kinematics::empty(n),
            target: start,
            frame: FrameState::empty(n),
            pairs: Vec::with_capacity(k),
            neighbour_states: Vec::with_capacity(k),
            followers: Vec::with_capacity(k),
            log: (params.follower.follower_observer == FollowerObserver::Relay).then(|| {
                LeaderLog::new(start, belief.reference_horizon_ticks)
                    .with_carry(params.follower.relay_carry)
            }),
            belief,
            low_level,
            wrench,
            role,
            heard_chi: vec![None; k],
            heard_state: vec![None; k],
            oracle_human: oracle.human_force,
            track_reference: (params.leader_layer == LeaderLayer::Reference)
                .then(|| Reference::from_spec(&params.trajectory, &initial)),
            own_history: std::collections::VecDeque::with_capacity(OWN_HISTORY),
            telemetry: Telemetry::default(),
        }
    }
}

impl RobotAgent {
    /// Reads the inbox: the neighbours' ^jĥ_h paired with this robot's own estimate of the
    /// same tick (for the consensus), their χ (valid at its tick, into the relay's log), and
    /// their states carried forward by their age.
    fn read_inbox(&mut self, s: &LocalSensors, inbox: &[Message]) {
        self.pairs.clear();
        for m in inbox {
            let Some(k) = self.belief.neighbours.iter().position(|&j| j == m.from) else {
                continue; // not a neighbour: the bus never does this, but be strict
            };
            // The consensus pairs, only where (35) runs (the tree sum hears its own fields).
            if let Some(hj) = m.human_wrench.filter(|_| self.wrench.tree.is_none()) {
                let own = self
                    .own_history
                    .iter()
                    .rev()
                    .find(|(t, _)| *t == m.sent_tick);
                if let Some((_, hi)) = own {
                    // With one stage the first is the estimate itself.
                    self.pairs
                        .push(([m.consensus_first_stage.unwrap_or(hj), hj], *hi));
                }
            }
            if let Some(tree) = self.wrench.tree.as_mut() {
                tree.hear(m.from, &m.wrench_sums);
            }
            if let Some(c) = m.chi_v {
                self.heard_chi[k] = Some((m.chi_valid_tick, c));
                if let Some(log) = self.log.as_mut() {
                    log.record(m.chi_valid_tick, c);
                }
            }
            // x_j is valid at the tick it was sent: the law carries it forward by its age.
            self.heard_state[k] = Some(NeighbourState {
                position: m.pose.translation.vector,
                rotation: m.pose.rotation,
                xd: m.twist,
                age_s: s.tick.saturating_sub(m.sent_tick) as f64 * self.belief.dt_s,
            });
        }
    }

    /// χ_v as this robot has it: the leader's own (its layer, or x_r,d), a follower's
    /// estimate by the observer (39) or from the relay's log.
    fn virtual_object(
        &mut self,
        s: &LocalSensors,
        pose: &crate::math::Iso3,
        twist: &Vec6,
        human: &Vec6,
    ) -> Chi {
        let dt = self.belief.dt_s;
        let leader = self
            .belief
            .neighbours
            .iter()
            .position(|&j| j.0 == self.belief.leader.0);
        // A message's χ is valid at the tick it was sent: carry it forward by its age.
        let now = s.tick;
        let aged =
            |h: &Option<(u64, Chi)>| h.map(|(t, c)| predict(&c, now.saturating_sub(t) as f64 * dt));
        match &mut self.role {
            Role::Leader { reference, shared } => match shared {
                Some(sc) => {
                    let p_h = pose.translation.vector;
                    let v_h = twist.fixed_rows::<3>(0).into_owned();
                    // Diagnostic only: the true human force instead of ^lĥ_h.
                    let h = match &self.oracle_human {
                        Some(human) => crate::math::stack(
                            &human.force(s.time_s, &p_h, &v_h),
                            &crate::math::Vec3::zeros(),
                        ),
                        None => *human,
                    };
                    sc.step(s.time_s, dt, &p_h, &v_h, &h)
                }
                None => reference.chi(s.time_s),
            },
            Role::Follower {
                estimate: FollowerEstimate::FiniteTime(observer),
            } => {
                // Publish the estimate valid now, then integrate it to the next tick.
                let valid_now = observer.chi;
                let leader_chi = leader.and_then(|k| aged(&self.heard_chi[k]));
                self.followers.clear();
                self.followers.extend(
                    self.heard_chi
                        .iter()
                        .enumerate()
                        .filter(|(k, _)| Some(*k) != leader)
                        .filter_map(|(_, c)| aged(c)),
                );
                observer.step(dt, &self.followers, leader_chi.as_ref());
                valid_now
            }
            Role::Follower {
                estimate: FollowerEstimate::Relay,
            } => self
                .log
                .as_ref()
                .map_or([Vec6::zeros(); 3], |l| l.reference(now, dt)),
        }
    }

    /// The low-level law's torques tracking `chi_tracked` (or x_r,d when every robot knows
    /// it), into `torques`; on the kinematic pass and Σ_h of this tick.
    fn low_level_torques(
        &mut self,
        s: &LocalSensors,
        est: &super::wrench_observer::WrenchEstimates,
        chi_tracked: Chi,
        torques: &mut DVector<f64>,
    ) {
        // With x_v = x_r,d every robot knows its target exactly (the task is common
        // knowledge); otherwise it tracks its own χ_v (the leader's, or its estimate).
        let target = match self.track_reference.as_ref() {
            Some(r) => r.chi(s.time_s),
            None => chi_tracked,
        };
        self.target = target;
        let frame = &self.frame;
        match &mut self.low_level {
            LowLevel::Hold(h) => torques.copy_from(&h.torques(&self.belief, s, frame)),
            LowLevel::Track(law) => {
                torques.copy_from(&law.torques(&self.belief, s, frame, &target))
            }
            LowLevel::Adaptive(law) => {
                self.neighbour_states.clear();
                self.neighbour_states
                    .extend(self.heard_state.iter().flatten().copied());
                torques.copy_from(law.torques(
                    &self.belief,
                    s,
                    &self.kinematics,
                    frame,
                    &target,
                    &self.neighbour_states,
                    est,
                    &INTERNAL_WRENCH_DESIRED,
                ));
            }
        }
    }

    /// What this tick's estimates were, for plots and tests.
    fn update_telemetry(&mut self, est: &super::wrench_observer::WrenchEstimates, chi: Chi) {
        let (leader, t_confidence) = match &self.role {
            Role::Leader {
                shared: Some(sc), ..
            } => (Some(sc.telemetry.clone()), sc.t_confidence),
            _ => (None, None),
        };
        self.telemetry = Telemetry {
            human_wrench: Some(est.human),
            internal_wrench: Some(est.internal),
            chi_v: Some(chi),
            leader,
            t_confidence,
            velocity_limited: matches!(&self.low_level, LowLevel::Adaptive(l) if l.velocity_limited),
            law: match &self.low_level {
                LowLevel::Adaptive(l) => Some(l.terms),
                _ => None,
            },
            signals: vec![],
        };
    }
}

impl Agent for RobotAgent {
    fn step(&mut self, s: &LocalSensors, inbox: &[Message], torques: &mut DVector<f64>) -> Message {
        self.read_inbox(s, inbox);
        self.belief.operational_frame_into(
            s.q.as_slice(),
            s.qd.as_slice(),
            &mut self.kinematics,
            &mut self.frame,
        );
        let est = self.wrench.step(
            s.tick,
            self.belief.dt_s,
            &self.frame.pose,
            &self.frame.twist,
            &s.grasp_wrench,
            &self.pairs,
        );
        if self.own_history.len() == OWN_HISTORY {
            self.own_history.pop_front();
        }
        self.own_history.push_back((s.tick, est.stages));
        let (pose, twist) = (self.frame.pose, self.frame.twist);
        let chi = self.virtual_object(s, &pose, &twist, &est.human);
        // The team's common reference (relay), else this robot's own χ_v or ^iχ̂_v.
        if self.belief.is_leader
            && let Some(log) = self.log.as_mut()
        {
            log.record(s.tick, chi);
        }
        let chi_tracked = self
            .log
            .as_ref()
            .map_or(chi, |l| l.reference(s.tick, self.belief.dt_s));
        self.low_level_torques(s, &est, chi_tracked, torques);
        self.update_telemetry(&est, chi);
        let mut message = self.belief.pose_message(s.tick, &self.frame);
        message.human_wrench = Some(est.human);
        message.consensus_first_stage = (self.wrench.consensus.order == 2).then_some(est.stages[0]);
        message.wrench_sums = est.tree;
        // What this robot publishes: the leader its χ_v; a relaying follower the freshest
        // leader χ_v it has, valid at that leader tick; an observing follower its ^iχ̂_v.
        let (valid, published) = match (&self.log, self.belief.is_leader) {
            (Some(log), false) => log.newest(),
            _ => (s.tick, chi),
        };
        message.chi_v = Some(published);
        message.chi_valid_tick = valid;
        message
    }

    fn telemetry(&self) -> Telemetry {
        self.telemetry.clone()
    }
}
