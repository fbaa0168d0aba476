//! The shared vocabulary of the layers above the robot model (docs/architecture.md, "Principles"):
//! robot ids, what a robot senses and sends, the object trajectory χ, the wrench a grasp applies,
//! and the team's closed chain (its constant data and its state).
//!
//! `world`, `control` and `analytic`, the layers above it, all speak it and none of them imports another: the world produces [`LocalSensors`] and
//! steps a [`TeamModel`], the agents consume sensors and exchange [`Message`]s, the analytic
//! engine integrates a [`TeamState`].

use nalgebra::DVector;

use crate::math::{Iso3, Mat3, Vec3, Vec6, stack};
use crate::model::Model;

/// Index of a robot in the team (0-based; the paper's robot `id.0 + 1`).
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize,
)]
pub struct RobotId(pub usize);

/// A plain index is a robot's id (tests and loops over `0..n`).
impl From<usize> for RobotId {
    fn from(i: usize) -> RobotId {
        RobotId(i)
    }
}

/// χ = [x; ẋ; ẍ], each `[p; rotation vector]` in SI units.
pub type Chi = [Vec6; 3];

/// A robot's own measurements at one tick.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct LocalSensors {
    pub tick: u64,
    /// Time of the tick [s].
    pub time_s: f64,
    /// Joint positions (base_x, base_y, j1 … j6) [m, rad], n.
    #[serde(with = "crate::math::plain_sequence")]
    pub q: DVector<f64>,
    /// Joint velocities [m/s, rad/s], n.
    #[serde(with = "crate::math::plain_sequence")]
    pub qd: DVector<f64>,
    /// h_i: the wrench this robot applies on the object, at Σ_h, world [N; N·m] (from the joint
    /// impulses of the last physics step, docs/architecture.md, "The physics with rapier").
    pub grasp_wrench: Vec6,
}

/// One broadcast: what the paper exchanges, plus what a scene's choices add (the relay's tick,
/// a second consensus stage, the tree sums; docs/architecture.md, "What a robot knows").
/// Fields a controller does not produce stay `None` (or empty); on the wire they may be left
/// out (docs/deployment.md).
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Message {
    /// The sender: the bus stamps it (`control::Bus::exchange`), so
    /// what an agent writes here is not trusted.
    pub from: RobotId,
    /// Tick at which it was sent.
    pub sent_tick: u64,
    /// x_j: the sender's pose of Σ_h through its own chain, world.
    pub pose: Iso3,
    /// ẋ_j: its twist `[v; ω]`, world [m/s; rad/s].
    pub twist: Vec6,
    /// ^jĥ_h: its estimate of the human wrench at Σ_h [N; N·m] (eq. 35).
    #[serde(default)]
    pub human_wrench: Option<Vec6>,
    /// The first consensus stage's output x₁ when the robot runs two
    /// (`gains.consensus_order = 2`; `human_wrench` is then the second's).
    #[serde(default)]
    pub consensus_first_stage: Option<Vec6>,
    /// ^jχ̂_v = [x_v, ẋ_v, ẍ_v] (eq. 39), position part as `[p; rotation vector]`.
    #[serde(default)]
    pub chi_v: Option<Chi>,
    /// The tick at which `chi_v` is valid: the sending tick, except for a relaying follower,
    /// which passes on the leader's χ_v of an earlier leader tick.
    #[serde(default)]
    pub chi_valid_tick: u64,
    /// With `gains.human_wrench_sum = "tree"`: the sender's partial sum of ξ over its subtree
    /// and the freshest total, each with its tick (module `control::wrench_tree`).
    #[serde(default)]
    pub wrench_sums: TreeSums,
    /// A law's own data (a law of `control::laws`; the paper's send none): at most
    /// [`crate::control::laws::MESSAGE_PAYLOAD_MAX`] numbers, or the host stops the run.
    #[serde(default)]
    pub payload: Vec<f64>,
}

/// What a robot sends for the tree sum: its partial sum S_i and the freshest total, each
/// with the tick of the ξ's it sums [N; N·m, at Σ_h].
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TreeSums {
    /// (tick, S_i): Σ of ξ_j(tick) over this robot's subtree.
    pub partial: Option<(u64, Vec6)>,
    /// (tick, −Σ_j ξ_j(tick)): ĥ_h from the leader's sum.
    pub total: Option<(u64, Vec6)>,
}

/// Wrench a grasp applied on the object during a step.
#[derive(Clone, Copy, Debug)]
pub struct JointWrench {
    /// Force on the object, world [N].
    pub force: Vec3,
    /// Pure couple on the object, world [N·m].
    pub couple: Vec3,
    /// Application point, world [m].
    pub point: Vec3,
}

impl JointWrench {
    /// `[F; moment about p]`, world.
    pub fn about(&self, p: &Vec3) -> Vec6 {
        stack(
            &self.force,
            &(self.couple + (self.point - p).cross(&self.force)),
        )
    }
}

/// The object's true geometry and mass.
#[derive(Clone, Debug)]
pub struct ObjectSpec {
    pub mass_kg: f64,
    /// About the COM, object axes [kg·m²].
    pub inertia: Mat3,
    /// Human grasp point Σ_h in the object frame [m].
    pub human_point: Vec3,
}

/// The object model a robot knows (Assumption 2), expressed at Σ_h.
#[derive(Clone, Debug)]
pub struct ObjectModel {
    pub mass_kg: f64,
    /// Inertia about the centre of mass, object axes [kg·m²].
    pub inertia: Mat3,
    /// Centre of mass in the Σ_h frame [m] (Σ_h is parallel to the object frame).
    pub com_in_h: Vec3,
}

/// Inertia of a solid cylinder about its COM, axis along z [kg·m²].
pub fn cylinder_inertia(m: f64, r: f64, h: f64) -> Mat3 {
    let ixx = m * (3.0 * r * r + h * h) / 12.0;
    Mat3::from_diagonal(&Vec3::new(ixx, ixx, 0.5 * m * r * r))
}

/// The team's closed chain, its constant (true) data: the robots, where they stand and grasp,
/// and the object. The world and the analytic engine are both built from it.
#[derive(Clone, Debug)]
pub struct TeamModel {
    /// Each robot's model (its own URDF: a team may mix robots).
    pub models: Vec<Model>,
    /// Root placement of each robot (world ← root).
    pub placements: Vec<Iso3>,
    /// Per robot, the index of its body carrying the grasp.
    pub ee_bodies: Vec<usize>,
    /// Per grasp: X_EG (end-effector body → grasp) and X_OG (object → grasp).
    pub grasp_frames: Vec<(Iso3, Iso3)>,
    pub object: ObjectSpec,
    /// Viscous joint friction [N·m·s/rad or N·s/m].
    pub joint_friction: f64,
    /// Gravity, world [m/s²].
    pub gravity: Vec3,
}

impl TeamModel {
    /// Team size N.
    pub fn robots(&self) -> usize {
        self.placements.len()
    }

    /// Robot `i`'s model.
    pub fn model(&self, i: usize) -> &Model {
        &self.models[i]
    }

    /// Robot `i`'s body carrying its grasp.
    pub fn ee_body(&self, i: usize) -> usize {
        self.ee_bodies[i]
    }

    /// Σ_h in robot i's end-effector body frame: grasp offset ∘ object-to-Σ_h (Assumption 1).
    pub fn x_eh(&self, i: usize) -> Iso3 {
        let (x_eg, x_og) = self.grasp_frames[i];
        let p = self.object.human_point;
        x_eg * x_og.inverse() * Iso3::translation(p.x, p.y, p.z)
    }
}

/// The chain's state.
#[derive(Clone, Debug)]
pub struct TeamState {
    /// Joint positions and velocities per robot, n each.
    pub q: Vec<DVector<f64>>,
    pub qd: Vec<DVector<f64>>,
    /// Object pose (world ← object; its origin is the COM).
    pub x_wo: Iso3,
    /// COM velocity and angular velocity, world.
    pub v_o: Vec3,
    pub w_o: Vec3,
}
