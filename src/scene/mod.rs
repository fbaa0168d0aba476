//! Scene files: the TOML schema (serde, `deny_unknown_fields`), its defaults (the paper's
//! Table 2 and Section 5) and the checks a scene must pass before anything runs.
//!
//! A scene is read once into [`Scene`] and never changes during a run (docs/architecture.md,
//! "Principles"). `--set key=value` overrides are applied to the TOML tree before it is typed, so
//! an override is checked exactly like the file.

mod validate;

use crate::checks::{self, Checked, Refusal};
use validate::{MAX_DELAY_TICKS, MAX_DT_S, MAX_PGS_ITERATIONS, MAX_SUBSTEPS, MAX_TEAM, MIN_DT_S};

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

pub use crate::control::adaptive::{AdaptiveGains, ExternalShare};
pub use crate::control::graph::Topology;
pub use crate::control::hold::HoldGains;
pub use crate::control::lqt::Feedforward;
pub use crate::control::reference::{TrajectoryKind, TrajectorySpec};
pub use crate::control::robot_agent::{LeaderLayer, LowLevelLaw};
pub use crate::control::shared_control::SharedControlGains;
pub use crate::control::trajectory_observer::{FollowerObserver, FollowerObserverGains};
pub use crate::control::wrench_observer::WrenchObserverGains;
pub use crate::model::InertiaPolicy;
pub use crate::model::human::{AxisSchedules, Human};
pub use crate::model::schedule::Schedule;

crate::choice! {
    /// The physics engine (`physics.engine`): rapier, or the analytic Udwadia–Kalaba closed
    /// chain integrated semi-implicitly with Baumgarte-stabilised grasps.
    pub enum Engine {
        Rapier = "rapier",
        Analytic = "analytic",
    }
}

crate::choice! {
    /// How rapier steps the robots' velocity-product forces (`physics.coriolis`), the Coriolis,
    /// centrifugal and gyroscopic terms c(q, q̇) of eq. (1).
    pub enum Coriolis {
        /// At the step's start velocities: M⁻¹(τ − c − g) is the continuous dynamics'
        /// acceleration, and a step is semi-implicit Euler: the grasp forces then agree with
        /// Udwadia–Kalaba to the tolerance `tests/analytic.rs` asserts, which `implicit` misses
        /// (`the_compare_needs_the_explicit_step_and_the_fade_in`; docs/upstream-rapier.md).
        Explicit = "explicit",
        /// rapier's own treatment: c linearised into the mass matrix over the step,
        /// (M + dt ∂c/∂q̇) q̈ = τ − c − g, which damps fast-spinning chains and differs from
        /// the continuous dynamics by dt ∂c/∂q̇ in the inertia.
        Implicit = "implicit",
    }
}

crate::choice! {
    /// How rapier's solver passes solve the grasps' rows (`physics.joint_sweeps`);
    /// docs/limits.md has the measurements.
    pub enum JointSweeps {
        /// `forward` for teams of up to [`JointSweeps::AUTO_EXACT_FROM`] − 1 robots, where it
        /// is stable and accurate, `exact` from there on.
        Auto = "auto",
        /// rapier's own order, first row to last on every pass. Its iteration's complex
        /// eigenvalues let the grasps of 8 or more robots on the 5 kg object open
        /// (docs/limits.md, "Many robots on a light object").
        Forward = "forward",
        /// Forwards and backwards on alternate passes (symmetric Gauss–Seidel): its iteration
        /// has real eigenvalues in [0, 1), so the unconverged part of a step cannot feed the
        /// next one with a growing oscillation; but it converges slowly per pass.
        Symmetric = "symmetric",
        /// No sweeps: the grasps form a star around the object, and every pass solves all
        /// their rows at once, exactly (one factorisation per robot, Woodbury's identity
        /// through the object's 6 × 6 block; rapier patch `rapier3d-f64-star-solve.diff`).
        Exact = "exact",
    }
}

impl JointSweeps {
    /// `auto` solves exactly from this many robots: the smallest team whose grasps of the
    /// paper's 5 kg object open under the forward sweep (docs/limits.md).
    pub const AUTO_EXACT_FROM: usize = 8;

    /// What a team of `n` robots runs: `auto` resolved, any other value as given.
    pub fn resolve(self, n: usize) -> JointSweeps {
        match self {
            JointSweeps::Auto if n >= Self::AUTO_EXACT_FROM => JointSweeps::Exact,
            JointSweeps::Auto => JointSweeps::Forward,
            other => other,
        }
    }
}

crate::choice! {
    /// Where the robots stand (`team.formation.kind`): only `ring`, each robot facing the
    /// object's centre from outside its grasp point.
    pub enum FormationKind {
        Ring = "ring",
    }
}

/// A bad scene: which file, which key, what was expected.
#[derive(Debug, thiserror::Error)]
#[error("{file}: `{key}`: {message}")]
pub struct SceneError {
    pub file: String,
    /// Dotted key path, e.g. `team.n` (`<file>` for whole-file problems).
    pub key: String,
    pub message: String,
}

impl SceneError {
    pub fn new(file: &str, key: impl Into<String>, message: impl Into<String>) -> Self {
        SceneError {
            file: file.to_owned(),
            key: key.into(),
            message: message.into(),
        }
    }
}

/// The built-in robot model (used when `team.urdf` is not given).
pub const BUILTIN_URDF: &str = include_str!("../../assets/urdf/mobile_smart_six.urdf");

/// The built-in robot's own values where a scene leaves a robot's keys unset (tuned on it;
/// any other URDF gets values derived from it, `model::derive`): its IK seed (a grasping
/// posture, elbow up), its standoff [m] and its hold gains per joint (base_x, base_y,
/// j1 … j6) [N/m or N·m/rad; N·s/m or N·m·s/rad].
pub mod builtin {
    pub const IK_SEED: [f64; 8] = [0.0, 0.0, 0.0, 0.6, -1.6, 0.0, -0.6, 0.0];
    pub const STANDOFF_M: f64 = 1.2;
    pub const HOLD_KP: [f64; 8] = [2.0e4, 2.0e4, 8.0e3, 8.0e3, 6.0e3, 1.0e3, 1.0e3, 3.0e2];
    pub const HOLD_KD: [f64; 8] = [4.0e3, 4.0e3, 1.2e3, 1.2e3, 8.0e2, 6.0e1, 6.0e1, 1.5e1];
}
pub const BUILTIN_URDF_NAME: &str = "builtin:mobile_smart_six";

/// A whole scene. Every field has a default; `scenes/paper.toml` spells the paper's study out.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Scene {
    /// Name of the scene (default: the file stem); the default output is `runs/<name>`.
    pub name: String,
    /// Simulated time [s].
    pub duration_s: f64,
    /// Seed of every random draw of the run (model errors, message loss).
    pub seed: u64,
    pub team: Team,
    pub object: Object,
    pub human: Human,
    pub graph: GraphSpec,
    pub gains: Gains,
    pub physics: Physics,
    pub record: RecordSpec,
    pub trajectory: TrajectorySpec,
    /// Each law's own parameters, `[laws.<name>]` (the law reads and checks its keys).
    pub laws: std::collections::BTreeMap<String, toml::Table>,
    /// Directory of the scene file, for relative paths (not a TOML key).
    #[serde(skip)]
    pub base_dir: PathBuf,
    /// The file the scene came from, for messages (not a TOML key).
    #[serde(skip)]
    pub source: String,
    /// The `--set` overrides it was read with, in order (not a TOML key): an agent in its own
    /// process reads the same file with the same overrides.
    #[serde(skip)]
    pub overrides: Vec<String>,
    /// What follows the network, derived at load (not a TOML key): `None` when the graph cannot
    /// be built (setup then refuses it).
    #[serde(skip)]
    pub network: Option<NetworkResolution>,
}

/// The network's figures, the gains derived from them, and which of the derived keys the
/// scene gave itself (those keep the scene's value).
#[derive(Clone, Debug)]
pub struct NetworkResolution {
    pub figures: crate::control::network::NetworkFigures,
    pub derived: crate::control::network::NetworkGains,
    /// `gains.*` keys the scene (or a `--set`) gave: not derived.
    pub given: Vec<&'static str>,
}

impl Default for Scene {
    fn default() -> Self {
        Scene {
            name: "scene".into(),
            duration_s: 20.0,
            seed: 1,
            team: Team::default(),
            object: Object::default(),
            human: Human::default(),
            graph: GraphSpec::default(),
            gains: Gains::default(),
            physics: Physics::default(),
            record: RecordSpec::default(),
            trajectory: TrajectorySpec::default(),
            laws: Default::default(),
            base_dir: PathBuf::from("."),
            source: "<defaults>".into(),
            overrides: vec![],
            network: None,
        }
    }
}

/// The robots: how many, which model, where they stand and where they grasp.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Team {
    /// Number of robots N (≥ 2).
    pub n: usize,
    /// The leader robot, 1-based as in the paper.
    pub leader: usize,
    /// URDF of every robot (relative to the scene file), unless its `[[team.robots]]` entry names
    /// its own; empty = the built-in mobile Smart SiX.
    pub urdf: String,
    /// Name of the URDF link that is the grasp point (unless a robot's entry names its own).
    pub tool_frame: String,
    pub formation: Formation,
    /// Explicit grasp points in the object frame [m], one per robot; empty = equally spaced on
    /// the rim, starting at `formation.phase_deg`.
    pub grasps_m: Vec<[f64; 3]>,
    /// Initial guess of the joint configuration for the inverse kinematics, one value per
    /// joint of the URDF in its order [m, rad]; empty = derived from the URDF: mid-range of
    /// each joint's limits, 0 for a continuous joint (the built-in robot: its grasping posture
    /// [0, 0, 0, 0.6, −1.6, 0, −0.6, 0]).
    pub ik_seed: Vec<f64>,
    /// A URDF link whose principal moments break the triangle inequality: `refuse` it, or
    /// `balance` it (raise its two smaller moments until the largest is their sum, as MuJoCo's
    /// `balanceinertia` does; every change is printed).
    pub inertia: InertiaPolicy,
    /// Joints of the URDF to lock at 0 (clamped into their limits), by name; a gripper's mimic
    /// joints and the joints they mimic are always locked.
    pub locked_joints: Vec<String>,
    /// Each robot's own keys, in team order: none (every robot is `team.*`) or one entry per
    /// robot; a key an entry leaves unset is the team's.
    pub robots: Vec<RobotEntry>,
    /// What the leader publishes as χ_v: `shared_control` (the virtual object of eqs. 8–25)
    /// or `reference` (x_v = x_r,d).
    pub leader_layer: LeaderLayer,
    /// Every robot's low-level law: `hold` (joint PD + gravity compensation at the initial
    /// configuration), `track` (joint-space tracking of x_v through differential IK) or
    /// `adaptive` (the paper's distributed adaptive law (41)–(47)).
    pub low_level: LowLevelLaw,
    /// Relative error of each robot's object model (mass and inertia, uniform ±, seeded;
    /// Section 5: 3 %). The world keeps the true model.
    pub object_model_error: f64,
    /// The law every robot runs, unless its `[[team.robots]]` entry names its own: `paper`
    /// (the paper's scheme, as `leader_layer` and `low_level` say), `impedance` (the
    /// decentralized Cartesian impedance baseline), `centralized` (the centralized upper bound,
    /// which knows the whole team and the object; whole team only) or a law a program
    /// registered (docs/controllers.md). Its parameters: `[laws.<name>]`.
    pub law: String,
}

impl Default for Team {
    fn default() -> Self {
        Team {
            n: 3,
            leader: 1,
            urdf: String::new(),
            tool_frame: "grasp".into(),
            formation: Formation::default(),
            grasps_m: vec![],
            ik_seed: vec![],
            inertia: InertiaPolicy::Refuse,
            locked_joints: vec![],
            robots: vec![],
            object_model_error: 0.03,
            low_level: LowLevelLaw::Hold,
            leader_layer: LeaderLayer::SharedControl,
            law: crate::control::laws::PAPER.into(),
        }
    }
}

impl Team {
    /// Its keys' ranges (`scene::validate` names a refusal `team.<field>`; what needs the
    /// URDF — the tool frame, the IK seed's length, reachability — is checked in `setup`).
    pub fn check(&self) -> Checked {
        if self.n > MAX_TEAM {
            return Err(Refusal::new(
                "n",
                format!("expected at most {MAX_TEAM} robots, found {}", self.n),
            ));
        }
        if self.n < 2 {
            return Err(Refusal::new(
                "n",
                format!("expected at least 2 robots, found {}", self.n),
            ));
        }
        if self.leader < 1 || self.leader > self.n {
            return Err(Refusal::new(
                "leader",
                format!(
                    "expected a robot between 1 and {} (1-based), found {}",
                    self.n, self.leader
                ),
            ));
        }
        self.formation.check().map_err(|r| r.within("formation"))?;
        if !self.grasps_m.is_empty() && self.grasps_m.len() != self.n {
            return Err(Refusal::new(
                "grasps_m",
                format!(
                    "expected {} grasp points (team.n), found {}",
                    self.n,
                    self.grasps_m.len()
                ),
            ));
        }
        checks::in_half_open(
            "object_model_error",
            self.object_model_error,
            0.0,
            0.5,
            "a relative error",
        )?;
        if !self.robots.is_empty() && self.robots.len() != self.n {
            return Err(Refusal::new(
                "robots",
                format!(
                    "expected one [[team.robots]] entry per robot ({}, team.n) or none, found {}",
                    self.n,
                    self.robots.len()
                ),
            ));
        }
        for (k, r) in self.robots.iter().enumerate() {
            r.check().map_err(|e| e.within(&format!("robots[{k}]")))?;
        }
        crate::check_fields!(self; finite_entries: [ik_seed])
    }
}

/// One robot's own keys (`[[team.robots]]`, one table per robot): a mixed team. Every key it
/// leaves unset is the team's.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotEntry {
    /// This robot's URDF (relative to the scene file); unset = `team.urdf`.
    pub urdf: Option<String>,
    /// The URDF link that is its grasp point; unset = `team.tool_frame`.
    pub tool_frame: Option<String>,
    /// Its horizontal distance from its grasp point to its root [m]; unset =
    /// `team.formation.standoff_m`, or derived from its URDF.
    pub standoff_m: Option<f64>,
    /// Its IK seed, one value per joint of its URDF [m, rad]; unset = `team.ik_seed`, or
    /// derived from its URDF.
    pub ik_seed: Option<Vec<f64>>,
    /// The law it runs; unset = `team.law` (`centralized` is for the whole team only).
    pub law: Option<String>,
}

impl RobotEntry {
    /// Its keys' ranges.
    pub fn check(&self) -> Checked {
        if let Some(s) = &self.standoff_m {
            checks::positive("standoff_m", s)?;
        }
        match &self.ik_seed {
            Some(seed) => checks::finite_entries("ik_seed", seed),
            None => Ok(()),
        }
    }
}

/// Where the robots stand: facing the object, `standoff_m` behind their grasp point.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Formation {
    /// Only `ring` for now: each robot faces the object centre from outside its grasp point.
    pub kind: FormationKind,
    /// Horizontal distance from a grasp point to the robot's root (on the floor) [m]; unset =
    /// derived from the arm's reach: the grasp 0.7 of the reach from the arm's shoulder
    /// (docs/robots.md; the built-in robot: 1.2 m).
    pub standoff_m: Option<f64>,
    /// Angle of the first rim grasp about the object's z axis [deg].
    pub phase_deg: f64,
}

impl Default for Formation {
    fn default() -> Self {
        Formation {
            kind: FormationKind::Ring,
            standoff_m: None,
            phase_deg: 0.0,
        }
    }
}

impl Formation {
    /// Its keys' ranges.
    pub fn check(&self) -> Checked {
        if let Some(s) = &self.standoff_m {
            checks::positive("standoff_m", s)?;
        }
        if !self.phase_deg.is_finite() {
            return Err(Refusal::new(
                "phase_deg",
                format!("expected a finite angle, found {}", self.phase_deg),
            ));
        }
        Ok(())
    }
}

/// The object: a solid cylinder with its axis along the object frame's z.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Object {
    /// Mass [kg] (Section 5: 5 kg).
    pub mass_kg: f64,
    /// Radius and height of the cylinder [m]; its inertia follows from them and the mass.
    pub radius_m: f64,
    pub height_m: f64,
    /// Initial position of the object's centre, world [m].
    pub position_m: [f64; 3],
    /// Initial orientation, roll-pitch-yaw [rad].
    pub rpy_rad: [f64; 3],
}

impl Default for Object {
    fn default() -> Self {
        Object {
            mass_kg: 5.0,
            radius_m: 1.0,
            height_m: 0.05,
            position_m: [0.0, 0.0, 0.94],
            rpy_rad: [0.0; 3],
        }
    }
}

impl Object {
    /// Its keys' ranges (`scene::validate` names a refusal `object.<field>`).
    pub fn check(&self) -> Checked {
        crate::check_fields!(self;
        positive: [mass_kg, radius_m, height_m];
        finite_entries: [position_m, rpy_rad])
    }
}

/// The communication graph and the channel.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GraphSpec {
    /// `line`, `ring`, `star` (centre: the leader), `complete` or `edges`.
    pub topology: Topology,
    /// Undirected edges between robots (1-based), for `topology = "edges"`.
    pub edges: Vec<[usize; 2]>,
    /// Extra message delay in ticks: a message sent at tick k is read at tick k + 1 + delay.
    pub delay_ticks: usize,
    /// Probability that a message is lost, drawn from the scene's seed.
    pub loss_probability: f64,
}

impl Default for GraphSpec {
    fn default() -> Self {
        GraphSpec {
            topology: Topology::Line,
            edges: vec![],
            delay_ticks: 0,
            loss_probability: 0.0,
        }
    }
}

impl GraphSpec {
    /// The channel's ranges (`scene::validate` names a refusal `graph.<field>`; the graph
    /// itself, and the followers' observer on it, are checked where it is built: `setup`).
    pub fn check(&self) -> Checked {
        if self.delay_ticks > MAX_DELAY_TICKS {
            return Err(Refusal::new(
                "delay_ticks",
                format!(
                    "expected at most {MAX_DELAY_TICKS} ticks, found {}",
                    self.delay_ticks
                ),
            ));
        }
        checks::in_half_open(
            "loss_probability",
            self.loss_probability,
            0.0,
            1.0,
            "a probability",
        )
    }
}

/// Controller gains, one `[gains]` table in the file: each block's keys sit side by side
/// (`serde(flatten)`) and each block is its controller's own parameter struct; defaults are
/// the paper's Table 2.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Gains {
    /// The leader's shared-control layer (8)–(25).
    #[serde(flatten)]
    pub leader: SharedControlGains,
    /// Every robot's wrench observer (28)–(35).
    #[serde(flatten)]
    pub wrench: WrenchObserverGains,
    /// The followers' trajectory observer (39).
    #[serde(flatten)]
    pub follower: FollowerObserverGains,
    /// The adaptive low-level law (41)–(47).
    #[serde(flatten)]
    pub adaptive: AdaptiveGains,
    /// Use the true human parameters in the LQT (the paper's p_v*, for comparison).
    pub lqt_true_human: bool,
    /// Each robot's initial model error, uniform ±, seeded (Section 5: 5 %).
    pub robot_model_error: f64,
    /// Diagnostic: the leader's layer reads the true human force instead of ^lĥ_h (the agent
    /// then knows more than the paper allows; for isolating the estimation loop).
    pub leader_true_human_force: bool,
    /// The hold controller of the simulator core (joint PD + gravity compensation).
    pub hold: HoldGains,
}

impl Default for Gains {
    fn default() -> Self {
        Gains {
            leader: SharedControlGains::default(),
            wrench: WrenchObserverGains::default(),
            follower: FollowerObserverGains::default(),
            adaptive: AdaptiveGains::default(),
            lqt_true_human: false,
            robot_model_error: 0.05,
            leader_true_human_force: false,
            hold: HoldGains::default(),
        }
    }
}

impl Gains {
    /// Every block's ranges, then this table's own keys (`scene::validate` names a refusal
    /// `gains.<field>`).
    pub fn check(&self) -> Checked {
        self.wrench.check()?;
        self.follower.check()?;
        self.leader.check()?;
        self.adaptive.check()?;
        self.hold.check().map_err(|r| r.within("hold"))?;
        checks::in_half_open(
            "robot_model_error",
            self.robot_model_error,
            0.0,
            0.5,
            "a relative error",
        )
    }
}

/// Physics settings (docs/architecture.md, "The physics with rapier").
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Physics {
    /// `rapier`, or `analytic`: the Udwadia–Kalaba closed chain integrated semi-implicitly with
    /// Baumgarte-stabilised grasps (the paper's own method; `substeps` and `pgs_iterations`
    /// are then unused).
    pub engine: Engine,
    /// Tick = control period = physics step [s].
    pub dt_s: f64,
    /// Rapier substeps per step (`num_solver_iterations`).
    pub substeps: usize,
    /// Rapier PGS iterations per substep (`num_internal_pgs_iterations`).
    pub pgs_iterations: usize,
    /// Viscous joint friction of every joint (η_i of eq. 1) [N·m·s/rad or N·s/m].
    pub joint_friction: f64,
    /// How rapier steps the robots' Coriolis, centrifugal and gyroscopic forces: `explicit` at
    /// the step's start velocities (the continuous dynamics' acceleration, semi-implicit Euler),
    /// `implicit` rapier's own linearisation of them into the mass matrix, M + dt ∂c/∂q̇, which
    /// damps fast-spinning chains but makes every grasp force ~3e-3 of itself off the
    /// continuous one on the paper's study (docs/study.md, item 6).
    pub coriolis: Coriolis,
    /// How rapier's solver passes solve the grasp rows: `forward` (rapier's own sweep; its
    /// step feedback grows for 8 or more robots on a light object), `symmetric` (forwards and
    /// backwards alternately; stable but slow to converge), `exact` (all grasp rows at once,
    /// a direct solve through the object), or `auto`: `forward` below 8 robots, `exact` from 8
    /// (docs/limits.md).
    pub joint_sweeps: JointSweeps,
}

impl Default for Physics {
    fn default() -> Self {
        Physics {
            engine: Engine::Rapier,
            dt_s: 0.001,
            substeps: 1,
            pgs_iterations: 16,
            joint_friction: 0.0,
            coriolis: Coriolis::Explicit,
            joint_sweeps: JointSweeps::Auto,
        }
    }
}

impl Physics {
    /// Its keys' ranges (`scene::validate` names a refusal `physics.<field>`).
    pub fn check(&self) -> Checked {
        crate::check_fields!(self; positive: [dt_s])?;
        if !(MIN_DT_S..=MAX_DT_S).contains(&self.dt_s) {
            return Err(Refusal::new(
                "dt_s",
                format!(
                    "expected a step in [{MIN_DT_S}, {MAX_DT_S}] s, found {:?}",
                    self.dt_s
                ),
            ));
        }
        if !(1..=MAX_SUBSTEPS).contains(&self.substeps) {
            return Err(Refusal::new(
                "substeps",
                format!("expected 1 to {MAX_SUBSTEPS}, found {}", self.substeps),
            ));
        }
        if !(1..=MAX_PGS_ITERATIONS).contains(&self.pgs_iterations) {
            return Err(Refusal::new(
                "pgs_iterations",
                format!(
                    "expected 1 to {MAX_PGS_ITERATIONS}, found {}",
                    self.pgs_iterations
                ),
            ));
        }
        crate::check_fields!(self; non_negative: [joint_friction])
    }
}

/// What a run writes.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
#[allow(non_snake_case)]
pub struct RecordSpec {
    /// Write `run.rrd` for the Rerun viewer.
    pub rrd: bool,
    /// Rate of the 3D entities in the `.rrd` [Hz] (scalars are recorded every tick).
    pub rate_3d_hz: f64,
    /// Write `metrics.csv`.
    pub metrics: bool,
    /// Band of the human-wrench estimate for its settling time [N] (the summary's
    /// `human_wrench_est_settle_s`). Default 3 N: the consensus chattering √6·γ·dt·(max degree)
    /// (1.5 N on the paper's line) plus the bias of a 3 % object-model error (≈ 1.5 N of the
    /// 49 N weight).
    pub estimate_band_N: f64,
}

impl Default for RecordSpec {
    fn default() -> Self {
        RecordSpec {
            rrd: true,
            rate_3d_hz: 100.0,
            metrics: true,
            estimate_band_N: 3.0,
        }
    }
}

impl RecordSpec {
    /// Its keys' ranges (`scene::validate` names a refusal `record.<field>`; the 3D rate
    /// against the step is checked there).
    pub fn check(&self) -> Checked {
        crate::check_fields!(self; positive: [estimate_band_N])
    }
}

/// The key and message of an error in the `[gains]` table, which serde reports at `gains`
/// for the blocks flattened into it: the first block that cannot read its keys, by its own
/// path, or a key that is not one of [`Gains`]'.
fn locate_gains_error(table: &toml::Value) -> Option<(String, String)> {
    fn read<T: serde::de::DeserializeOwned>(table: &toml::Value) -> Result<(), (String, String)> {
        serde_path_to_error::deserialize::<_, T>(table.clone())
            .map(|_| ())
            .map_err(|e| {
                (
                    format!("gains.{}", e.path()),
                    e.into_inner().message().to_owned(),
                )
            })
    }
    let blocks = [
        read::<SharedControlGains>(table),
        read::<WrenchObserverGains>(table),
        read::<FollowerObserverGains>(table),
        read::<AdaptiveGains>(table),
    ];
    if let Some(Err(e)) = blocks.into_iter().find(Result::is_err) {
        return Some(e);
    }
    // Every key: the defaults' serialised, with the optional shorthands set.
    let mut all = Gains::default();
    let l = &mut all.leader;
    (l.q_rp, l.q_ro, l.m_vp, l.m_vo) = (Some(0.0), Some(0.0), Some(0.0), Some(0.0));
    let known: Vec<String> = match toml::Value::try_from(all) {
        Ok(toml::Value::Table(t)) => t.keys().cloned().collect(),
        _ => vec![],
    };
    let toml::Value::Table(given) = table else {
        return None;
    };
    let unknown = given.keys().find(|k| !known.contains(k))?;
    Some((
        format!("gains.{unknown}"),
        format!(
            "unknown field `{unknown}`, expected one of `{}`",
            known.join("`, `")
        ),
    ))
}

impl Scene {
    /// Reads, overrides (`key=value` pairs, TOML syntax for the value) and validates a scene.
    pub fn load(path: &Path, overrides: &[String]) -> Result<Scene, SceneError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|e| SceneError::new(&file, "<file>", format!("cannot read: {e}")))?;
        let base_dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
        let stem = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "scene".into());
        Scene::from_toml_str(&text, &file, &stem, base_dir, overrides)
    }

    /// Same as [`Scene::load`] from text; `file` names the source in messages.
    pub fn from_toml_str(
        text: &str,
        file: &str,
        default_name: &str,
        base_dir: PathBuf,
        overrides: &[String],
    ) -> Result<Scene, SceneError> {
        let mut doc: toml::Table = toml::from_str(text).map_err(|e| {
            SceneError::new(file, "<file>", format!("not valid TOML: {}", e.message()))
                .with_span(text, e.span())
        })?;
        for o in overrides {
            apply_override(&mut doc, o).map_err(|(key, msg)| SceneError::new(file, key, msg))?;
        }
        if !doc.contains_key("name") {
            doc.insert("name".into(), toml::Value::String(default_name.into()));
        }
        // serde would fill a struct from an array by position (`gains = []` resets every gain,
        // `physics = ["analytic", 0.0005]` sets fields in order): tables must be tables.
        if let Ok(toml::Value::Table(reference)) = toml::Value::try_from(Scene::default()) {
            check_tables(&doc, &reference, "").map_err(|key| {
                SceneError::new(
                    file,
                    key,
                    "expected a table (`[section]` or `{ key = … }`)".to_string(),
                )
            })?;
        }
        let gains_table = doc.get("gains").cloned();
        let mut scene: Scene =
            serde_path_to_error::deserialize(toml::Value::Table(doc)).map_err(|e| {
                let key = e.path().to_string();
                let message = e.into_inner().message().to_owned();
                // serde does not follow a path into a flattened block: find the key there.
                if key == "gains"
                    && let Some((key, message)) = gains_table.as_ref().and_then(locate_gains_error)
                {
                    return SceneError::new(file, key, message);
                }
                SceneError::new(
                    file,
                    if key == "." { "<file>".into() } else { key },
                    message,
                )
            })?;
        scene.base_dir = base_dir;
        scene.source = file.to_owned();
        scene.overrides = overrides.to_vec();
        scene.gains.leader.apply_shorthands();
        validate::validate(&scene)?;
        scene.derive_network_gains(gains_table.as_ref());
        Ok(scene)
    }

    /// Fills the gains that follow the network ([`crate::control::network`]) where the scene
    /// (`gains`, the table as given with its overrides) did not set them.
    fn derive_network_gains(&mut self, gains: Option<&toml::Value>) {
        use crate::control::network::{NetworkFigures, NetworkGains};
        let g = &self.graph;
        let leader = self.leader().0;
        let Ok(graph) =
            crate::control::graph::Graph::from_spec(g.topology, &g.edges, self.team.n, leader)
        else {
            return;
        };
        let figures =
            NetworkFigures::of(&graph, leader, g.delay_ticks).with_loss(g.loss_probability);
        let derived = NetworkGains::derive(
            &figures,
            self.physics.dt_s,
            self.gains.wrench.human_wrench_sum,
        );
        self.gains.wrench.human_wrench_sum = derived.human_wrench_sum;
        let mut given = vec![];
        for (key, value) in derived.keys() {
            if gains.and_then(|t| t.get(key)).is_some() {
                given.push(key);
                continue;
            }
            *network_gain(&mut self.gains, key) = value;
        }
        self.network = Some(NetworkResolution {
            figures,
            derived,
            given,
        });
    }

    /// What `comanip check` says of the physics the scene runs on: the engine and its step.
    pub fn engine_report(&self) -> String {
        let p = &self.physics;
        match p.engine {
            Engine::Rapier => format!(
                "engine: rapier, dt {} s, {} substep(s), {} PGS iterations, grasp rows by {}, {} Coriolis\n",
                p.dt_s,
                p.substeps,
                p.pgs_iterations,
                match p.joint_sweeps.resolve(self.team.n) {
                    JointSweeps::Exact => "the exact solve",
                    JointSweeps::Symmetric => "symmetric sweeps",
                    _ => "forward sweeps",
                },
                p.coriolis,
            ),
            Engine::Analytic => format!(
                "engine: analytic (Udwadia–Kalaba), dt {} s; rapier's keys (substeps, PGS \
                 iterations, sweeps, Coriolis) are not used\n",
                p.dt_s
            ),
        }
    }

    /// What `comanip check` says of the network: its figures and each derived gain, with
    /// the value the scene runs with.
    pub fn network_report(&self) -> Option<String> {
        let r = self.network.as_ref()?;
        let f = &r.figures;
        let d = &r.derived;
        let mut out = format!(
            "network: N = {}, λ₂ = {:.4}, λ_max = {:.4}, edge expansion h = {:.4}{}, diameter {}, \
             leader eccentricity {}, messages {} tick(s) old\n\
             consensus: slope g = {:.4} per tick, slowest time constant T = {:.1} ms; relay \
             horizon {} ticks, carried forward with {}\n",
            f.n,
            f.lambda_2,
            f.lambda_max,
            f.edge_expansion,
            if f.expansion_exact {
                ""
            } else {
                " (Cheeger bound λ₂/2)"
            },
            f.diameter,
            f.leader_eccentricity,
            f.message_age_ticks,
            d.consensus_slope,
            d.consensus_time_constant_s * 1e3,
            d.relay_horizon_ticks,
            match self
                .gains
                .follower
                .relay_carry
                .for_horizon(d.relay_horizon_ticks as u64)
            {
                crate::control::trajectory_observer::RelayCarry::Jerk => "the jerk",
                _ => "constant acceleration",
            },
        );
        out += &match self.gains.wrench.human_wrench_sum {
            crate::control::network::HumanWrenchSum::Tree => format!(
                "  gains.human_wrench_sum = \"tree\": ĥ_h summed over the leader's tree, {} ticks \
                 old at the leader (γ and c unused)\n",
                d.relay_horizon_ticks
            ),
            other => format!("  gains.human_wrench_sum = \"{other}\": ĥ_h by (35)'s consensus\n"),
        };
        let mut gains = self.gains.clone();
        for (key, value) in d.keys() {
            let run = *network_gain(&mut gains, key);
            if r.given.contains(&key) {
                out += &format!("  gains.{key} = {run} (the scene's; derived: {value})\n");
            } else {
                out += &format!("  gains.{key} = {run} (derived)\n");
            }
        }
        Some(out)
    }

    /// The leader robot (`team.leader` is 1-based, as in the paper).
    pub fn leader(&self) -> crate::team::RobotId {
        crate::team::RobotId(self.team.leader - 1)
    }

    /// Number of ticks of the run.
    pub fn ticks(&self) -> u64 {
        (self.duration_s / self.physics.dt_s).round() as u64
    }

    /// Grasp points in the object frame [m], one per robot.
    pub fn grasp_points(&self) -> Vec<[f64; 3]> {
        if !self.team.grasps_m.is_empty() {
            return self.team.grasps_m.clone();
        }
        let n = self.team.n;
        (0..n)
            .map(|k| {
                let th = self.team.formation.phase_deg.to_radians()
                    + 2.0 * std::f64::consts::PI * k as f64 / n as f64;
                [
                    self.object.radius_m * th.cos(),
                    self.object.radius_m * th.sin(),
                    0.0,
                ]
            })
            .collect()
    }

    /// The resolved scene as TOML (what `comanip check` prints).
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).unwrap_or_else(|e| format!("# cannot print: {e}"))
    }
}

impl SceneError {
    fn with_span(mut self, text: &str, span: Option<std::ops::Range<usize>>) -> Self {
        if let Some(s) = span {
            let line = text[..s.start.min(text.len())].matches('\n').count() + 1;
            self.message = format!("line {line}: {}", self.message);
        }
        self
    }
}

/// The gain behind one of [`crate::control::network::NetworkGains::keys`].
fn network_gain<'a>(gains: &'a mut Gains, key: &str) -> &'a mut f64 {
    match key {
        "gamma" => &mut gains.wrench.gamma,
        "consensus_layer" => &mut gains.wrench.consensus_layer,
        "observer_settle_s" => &mut gains.leader.observer_settle_s,
        "admittance_filter_s" => &mut gains.leader.admittance_filter_s,
        other => unreachable!("{other} is not one of NetworkGains::keys"),
    }
}

/// The first key (dotted) whose value is not a table where the scene's structure has one.
fn check_tables(doc: &toml::Table, reference: &toml::Table, prefix: &str) -> Result<(), String> {
    for (key, value) in doc {
        let Some(toml::Value::Table(sub)) = reference.get(key) else {
            continue;
        };
        let path = if prefix.is_empty() {
            key.clone()
        } else {
            format!("{prefix}.{key}")
        };
        match value {
            toml::Value::Table(t) => check_tables(t, sub, &path)?,
            _ => return Err(path),
        }
    }
    Ok(())
}

/// Sets `a.b.c = value` in the TOML tree; the value is parsed as TOML, else taken as a string.
fn apply_override(doc: &mut toml::Table, assignment: &str) -> Result<(), (String, String)> {
    let Some((key, raw)) = assignment.split_once('=') else {
        return Err((
            assignment.to_owned(),
            "an override must look like key=value (e.g. team.n=6)".into(),
        ));
    };
    let key = key.trim();
    let raw = raw.trim();
    if raw.contains(['\n', '\r']) {
        return Err((
            key.to_owned(),
            "an override's value must be one line (it was cut at the line break before)".into(),
        ));
    }
    let value = toml::from_str::<toml::Table>(&format!("v = {raw}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(raw.to_owned()));
    let parts: Vec<&str> = key.split('.').collect();
    let mut table = doc;
    for (i, p) in parts.iter().enumerate() {
        if i + 1 == parts.len() {
            table.insert((*p).to_owned(), value);
            return Ok(());
        }
        let entry = table
            .entry((*p).to_owned())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        table = entry.as_table_mut().ok_or_else(|| {
            (
                parts[..=i].join("."),
                "is not a table, cannot set a key inside it".to_owned(),
            )
        })?;
    }
    Ok(())
}
