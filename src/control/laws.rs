//! Laws a scene selects by name (`team.law`, `team.robots[k].law`; docs/controllers.md): the
//! paper's scheme, the baselines, and any law a program registers with [`register`] before it
//! runs a scene. A law is an [`Agent`]: its own sensors and its neighbours' messages in, its
//! joint torques and one message out, built from what its robot knows ([`LawInput`]). It
//! cannot reach the truth: the host steps it exactly as the paper's agents.
//!
//! The registry is the process's (as a plugin registry is): an agent process that
//! `--agents processes` spawns runs the same executable, so a law registered before
//! [`crate::cli::main`] is known there too.

use std::sync::{Arc, RwLock};

use super::agent::{Agent, Belief, Oracle};
use super::reference::TrajectorySpec;
use super::robot_agent::AgentParams;

/// The paper's scheme (`team.leader_layer`, `team.low_level`): the default law.
pub const PAPER: &str = "paper";
/// The centralized computed-torque baseline: one controller that knows every robot and the
/// object exactly (`sim::centralized`), the upper bound. Only for the whole team.
pub const CENTRALIZED: &str = "centralized";
/// The decentralized Cartesian impedance baseline (examples/impedance/law.rs, compiled as
/// `crate::baselines::impedance`).
pub const IMPEDANCE: &str = "impedance";

/// The largest message a law may send: its [`crate::team::Message::payload`] length [numbers].
/// The host stops a run whose law sends more, naming the robot and the tick.
pub const MESSAGE_PAYLOAD_MAX: usize = 64;

/// The gains the scene resolves for a robot, the same a built-in law gets
/// (docs/robots.md, "Derived gains"): a law may use them or read its own `[laws.<name>]` keys.
#[derive(Clone, Debug)]
pub struct RobotGains {
    /// The adaptive law's κ [N·s/m], K_s [N·s/m] and k_p [1/s] at Σ_h: (K_s + κ) is a velocity
    /// gain stable on the team's closed chain, (K_s + κ)·k_p the paper's position stiffness.
    pub kappa: f64,
    pub k_s: f64,
    pub k_p: f64,
    /// Null-space damping d₀, stable on this robot's self-motion [N·m·s/rad].
    pub null_damping: f64,
    /// The hold law's joint gains K_p, K_d (one per joint).
    pub hold_kp: Vec<f64>,
    pub hold_kd: Vec<f64>,
}

/// What a law is built from: its robot's knowledge and the scene's parameters for it.
pub struct LawInput<'a> {
    /// What the robot knows (its model, estimate, grasp, neighbours, the object model).
    pub belief: &'a Belief,
    /// The scene's `[laws.<name>]` table (empty when the scene has none).
    pub params: &'a toml::Table,
    /// x_r,d, the robots' desired trajectory of Σ_h, known to every robot.
    pub trajectory: &'a TrajectorySpec,
    pub gains: &'a RobotGains,
    /// The paper's agent's parameters and what the scene's diagnostics let it read: a law that
    /// keeps the paper's upper layer (the human's estimation, the shared control, the
    /// followers' observer) builds a `control::robot_agent::RobotAgent` from them and tracks
    /// its [`target`](super::robot_agent::RobotAgent::target).
    pub paper: &'a AgentParams,
    pub oracle: &'a Oracle,
}

/// Builds a robot's law; an error says which `[laws.<name>]` key is wrong and how.
pub type Builder = dyn Fn(&LawInput) -> Result<Box<dyn Agent>, String> + Send + Sync;

/// The registered laws, by name, in registration order.
type Registry = Vec<(String, Arc<Builder>)>;

static LAWS: RwLock<Registry> = RwLock::new(Vec::new());

/// Registers a law under `name`, for scenes to select. Refuses the built-in names and a name
/// already registered.
pub fn register(
    name: &str,
    build: impl Fn(&LawInput) -> Result<Box<dyn Agent>, String> + Send + Sync + 'static,
) -> Result<(), String> {
    if names().iter().any(|n| n == name) {
        return Err(format!("a law named {name:?} exists already"));
    }
    if name.is_empty()
        || !name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "_-".contains(c))
    {
        return Err(format!(
            "a law's name is letters, digits, `_` and `-`, found {name:?}"
        ));
    }
    let mut laws = LAWS.write().unwrap_or_else(|e| e.into_inner());
    laws.push((name.to_owned(), Arc::new(build)));
    Ok(())
}

/// Every law a scene can name: the paper's, the two baselines, and the registered ones.
pub fn names() -> Vec<String> {
    let laws = LAWS.read().unwrap_or_else(|e| e.into_inner());
    [
        PAPER.to_owned(),
        CENTRALIZED.to_owned(),
        IMPEDANCE.to_owned(),
    ]
    .into_iter()
    .chain(laws.iter().map(|(n, _)| n.clone()))
    .collect()
}

/// Removes a registered law (a binding that registers a law for one run removes it after;
/// nothing happens for a name never registered or a built-in).
pub fn unregister(name: &str) {
    let mut laws = LAWS.write().unwrap_or_else(|e| e.into_inner());
    laws.retain(|(n, _)| n != name);
}

/// What a law that cannot go on raises (`std::panic::resume_unwind(Box::new(LawFailure(…)))`):
/// the host stops the run as `failed` with this text after the robot and the tick, as for a
/// panic, and without the panic hook's report (the Python binding's exceptions use it).
#[derive(Clone, Debug)]
pub struct LawFailure(pub String);

/// The registered law `name`'s builder (not a built-in's: setup builds those itself).
pub fn builder(name: &str) -> Option<Arc<Builder>> {
    let laws = LAWS.read().unwrap_or_else(|e| e.into_inner());
    laws.iter().find(|(n, _)| n == name).map(|(_, b)| b.clone())
}

/// A TOML number (a float, or an integer read as one); None for anything else. For a law that
/// reads its `[laws.<name>]` keys.
pub fn number(value: &toml::Value) -> Option<f64> {
    value
        .as_float()
        .or_else(|| value.as_integer().map(|i| i as f64))
}

/// The centralized baseline's gains (`[laws.centralized]`; `sim::centralized`).
#[derive(Clone, Copy, Debug)]
pub struct CentralizedGains {
    /// Natural frequency of the critically damped error of Σ_h: K_p = ω², K_d = 2ω [rad/s].
    pub omega_rad_s: f64,
    /// Damping of the arms' self-motion [1/s].
    pub null_damping: f64,
    /// k₀ of the posture term in the arms' null space [1/s].
    pub null_posture_gain: f64,
}

impl CentralizedGains {
    /// From the `[laws.centralized]` table (defaults 10 rad/s, 20 1/s and 2 1/s); fails naming a
    /// wrong key.
    pub fn from_table(params: &toml::Table) -> Result<CentralizedGains, String> {
        if let Some(key) = params
            .keys()
            .find(|k| !["omega_rad_s", "null_damping", "null_posture_gain"].contains(&k.as_str()))
        {
            return Err(format!(
                "unknown key `{key}`, expected `omega_rad_s`, `null_damping` or \
                 `null_posture_gain`"
            ));
        }
        let positive = |key: &str, default: f64| match params.get(key) {
            None => Ok(default),
            Some(v) => match number(v) {
                Some(x) if x.is_finite() && x > 0.0 => Ok(x),
                _ => Err(format!("`{key}`: expected a finite number > 0, found {v}")),
            },
        };
        Ok(CentralizedGains {
            omega_rad_s: positive("omega_rad_s", 10.0)?,
            null_damping: positive("null_damping", 20.0)?,
            null_posture_gain: positive("null_posture_gain", 2.0)?,
        })
    }
}
