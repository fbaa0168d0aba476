//! What an agent is allowed to know and do (docs/architecture.md, "Principles"): it sees its own
//! [`LocalSensors`] and its inbox, knows its own [`Belief`] (its model, where it stands, how it
//! grasps, the object model of Assumption 2, its neighbours), writes its joint torques into the
//! host's buffer and returns one message. Nothing else reaches it: the signature is the paper's
//! distributed claim. The beliefs are built in one place, `setup::belief`; what a diagnostic may
//! read of the truth comes in explicitly, as an [`Oracle`].

use nalgebra::DVector;

use crate::math::{Iso3, Vec3, Vec6};
use crate::model::Model;
use crate::model::kinematics::{FrameState, Kinematics, frame_state};
pub use crate::team::{LocalSensors, Message, ObjectModel, RobotId};

/// What an agent estimated at its last step, for plots and tests only (never fed back).
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct Telemetry {
    /// ^iĥ_h at Σ_h [N; N·m].
    pub human_wrench: Option<Vec6>,
    /// ĥ_int,i at Σ_h [N; N·m].
    pub internal_wrench: Option<Vec6>,
    /// The χ_v this robot uses (the leader's own, a follower's estimate).
    pub chi_v: Option<[Vec6; 3]>,
    /// The leader's shared-control layer.
    pub leader: Option<crate::control::shared_control::SharedControlTelemetry>,
    /// First time the leader's confidence index became 1 [s].
    pub t_confidence: Option<f64>,
    /// The low level scaled its joint reference velocity down to the URDF's speed limits.
    pub velocity_limited: bool,
    /// The adaptive law's task-space terms (plots only).
    pub law: Option<LawTerms>,
    /// A law's own signals, `(name, value)`: the names its telemetry holds before its first
    /// step are declared, and recorded every tick as `plots/robot_<i>/signals/<name>` in
    /// metrics.csv and the .rrd (a declared name missing later reads NaN; one not declared is
    /// not recorded). A name is letters, digits, `_`, `-` and `.`.
    #[serde(default)]
    pub signals: Vec<(String, f64)>,
}

/// The task-space terms of the adaptive law (45)–(46) at one tick, world, at Σ_h; wrenches
/// [N; N·m], velocities [m/s; rad/s]. Recorded so that a misbehaving loop can be read term by
/// term.
#[derive(Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct LawTerms {
    /// s_i = ρ_i − ẋ_i (43).
    pub s: Vec6,
    /// (K_s + κ_i) s_i: the velocity-error feedback of (45)–(46a).
    pub feedback: Vec6,
    /// Δ̂u_f,i (44): the internal-wrench integral.
    pub du_f: Vec6,
    /// Term c of (46): the robot's share of the external wrench.
    pub share: Vec6,
    /// κ_i(t) (46) [N·s/m].
    pub kappa: f64,
}

/// A controller of one robot.
pub trait Agent: Send {
    /// One control period: this robot's joint torques/forces into `torques` [N·m, N] (n,
    /// saturated by the world at the URDF limits) and its one message. `inbox` holds the
    /// neighbours' messages delivered this tick.
    fn step(
        &mut self,
        sensors: &LocalSensors,
        inbox: &[Message],
        torques: &mut DVector<f64>,
    ) -> Message;

    /// Its latest internal estimates.
    fn telemetry(&self) -> Telemetry {
        Telemetry::default()
    }
}

/// What one robot knows before the run starts: its own model and geometry, its neighbours,
/// its models of itself and of the object with their errors (Section 5), the leader's prior
/// on the human.
#[derive(Clone, Debug)]
pub struct Belief {
    pub id: RobotId,
    /// Team size N.
    pub team_size: usize,
    pub is_leader: bool,
    /// The leader robot.
    pub leader: RobotId,
    /// Neighbours N_i in the communication graph.
    pub neighbours: Vec<RobotId>,
    /// Age [ticks] of the leader's information at the robot farthest from it: its hop
    /// distance times (message delay + 1). The horizon of the synchronised relay.
    pub reference_horizon_ticks: u64,
    /// Its place in the leader's breadth-first tree, for the tree sum of ĥ_h
    /// (`gains.human_wrench_sum = "tree"`).
    pub sum_tree: crate::control::wrench_tree::SumTree,
    /// The robot's own model: its URDF, whose kinematics it knows exactly (the simulator's
    /// truth reads the same file).
    pub model: Model,
    /// Its initial estimate of its own dynamics: the URDF's inertial parameters with Section
    /// 5's seeded error (uniform ±`gains.robot_model_error`), the adaptive law's π̂(0).
    pub dynamics_estimate: Model,
    /// Where its root stands (world ← root), known by localisation.
    pub x_wr: Iso3,
    /// Index of the body carrying the grasp.
    pub ee_body: usize,
    /// Σ_h in the end-effector body frame (grasp offset ∘ object-to-Σ_h offset, Assumption 1).
    pub x_eh: Iso3,
    /// Viscous joint friction coefficient [N·m·s/rad or N·s/m].
    pub joint_friction: f64,
    /// The initial joint configuration (from IK), n.
    pub q_initial: Vec<f64>,
    /// Its object model (Assumption 2), with Section 5's seeded error.
    pub object: ObjectModel,
    /// The leader's prior π̂_h(0) = [d; k; K p_h,d] (the true π_h(0) with Section 5's seeded
    /// error); `None` for a follower.
    pub human_prior: Option<[f64; 9]>,
    pub gravity: Vec3,
    /// Control period [s].
    pub dt_s: f64,
}

/// What a diagnostic lets an agent read of the truth, explicitly (the paper's agents read
/// none of it; every field `None` by default).
#[derive(Clone, Debug, Default)]
pub struct Oracle {
    /// `gains.leader_true_human_force`: the leader's layer reads the scripted human's force
    /// instead of its estimate ^lĥ_h.
    pub human_force: Option<crate::model::human::HumanModel>,
    /// `gains.lqt_true_human`: the LQT uses the true π_h (the paper's p_v*).
    pub lqt_human: Option<crate::model::human::HumanModel>,
}

impl Belief {
    /// Σ_h through this robot's own chain: pose, twist, Jacobian and J̇q̇.
    pub fn operational_frame(&self, q: &[f64], qd: &[f64]) -> FrameState {
        frame_state(
            &self.model,
            &self.x_wr,
            q,
            qd,
            Some(self.ee_body),
            &self.x_eh,
        )
    }

    /// [`Belief::operational_frame`] in place: the kinematic pass `k` at (q, q̇) and the frame
    /// on it (no allocation).
    pub fn operational_frame_into(
        &self,
        q: &[f64],
        qd: &[f64],
        k: &mut Kinematics,
        frame: &mut FrameState,
    ) {
        k.update(&self.model, &self.x_wr, q, qd, None);
        frame.update(&self.model, k, Some(self.ee_body), &self.x_eh);
    }

    /// The message carrying only x_i and ẋ_i.
    pub fn pose_message(&self, tick: u64, frame: &FrameState) -> Message {
        Message {
            from: self.id,
            sent_tick: tick,
            pose: frame.pose,
            twist: frame.twist,
            human_wrench: None,
            consensus_first_stage: None,
            chi_v: None,
            chi_valid_tick: tick,
            wrench_sums: Default::default(),
            payload: vec![],
        }
    }
}
