//! Each robot's controller in its own process, over Zenoh (docs/deployment.md): the simulator
//! is the plant ([`plant::ProcessHost`], a Zenoh router), every agent a client
//! ([`agent::run_agent`]) that could run on its robot's own computer unchanged.
//!
//! Key expressions (robots 1-based, as in the paper and `--robot`):
//!
//! ```text
//! comanip/<run>/robot/<i>/sensors   plant → agent i   ToAgent: its LocalSensors, or End
//! comanip/<run>/robot/<i>/torques   agent i → plant   Reply: τ_i, telemetry, link counts
//! comanip/<run>/robot/<i>/message   agent i → its graph neighbours   Message (eq. 35, 39)
//! comanip/<run>/robot/<i>/error     agent i → plant   UTF-8 text: why it stops (the run fails)
//! comanip/<run>/robot/<i>/alive     agent i's liveliness token (the plant sees it leave)
//! comanip/<run>/plant               the plant's liveliness token (an agent sees it leave)
//! ```
//!
//! Payloads are postcard (serde, f64 bit-exact) or, with `--wire json`, JSON (Zenoh encoding
//! `application/json`, for agents in other languages; docs/deployment.md specifies it). Every
//! decoder reads both, by the sample's encoding. An agent subscribes to its own sensors and
//! to its neighbours' messages only; a message that does not parse, or whose sender field is
//! not the robot of its key, is refused and counted. The plant checks every message too (the
//! referee of the run): one that does not parse, claims another sender or carries more than
//! the payload limit stops the run, naming the robot and the tick.

pub mod agent;
pub mod plant;

use serde::{Deserialize, Serialize};
use zenoh::bytes::Encoding;

use crate::control::agent::Telemetry;
use crate::scene::Scene;
use crate::team::{LocalSensors, RobotId};

/// What the plant sends an agent.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub enum ToAgent {
    /// Its sensors of a tick: step on them.
    Sensors(LocalSensors),
    /// The run is over: exit.
    End,
}

/// An agent's answer to its sensors of `tick`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Reply {
    pub tick: u64,
    /// τ_i [N·m, N], n.
    pub torques: Vec<f64>,
    /// For the plots (none from an agent that does not estimate).
    #[serde(default)]
    pub telemetry: Telemetry,
    /// Its link so far.
    #[serde(default)]
    pub counts: LinkCounts,
    /// [`fingerprint`] of the scene the agent was built from.
    pub fingerprint: u64,
    /// Wall time of its step for this tick [µs] (the rest of the round trip is transport).
    #[serde(default)]
    pub step_us: f64,
}

/// One agent's messages so far.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct LinkCounts {
    /// Neighbour messages it stepped on.
    pub delivered: u64,
    /// Dropped by the channel's loss draw (`graph.loss_probability`).
    pub lost: u64,
    /// Real-time mode: a neighbour's message of the tick the in-process bus would have
    /// delivered had not arrived when the agent stepped.
    pub late: u64,
    /// Did not parse, or claimed another sender than its key's robot.
    pub refused: u64,
}

/// The key expressions of one run.
#[derive(Clone, Debug)]
pub struct Keys {
    pub run: String,
}

impl Keys {
    fn robot(&self, i: RobotId, what: &str) -> String {
        format!("comanip/{}/robot/{}/{what}", self.run, i.0 + 1)
    }
    pub fn sensors(&self, i: RobotId) -> String {
        self.robot(i, "sensors")
    }
    pub fn torques(&self, i: RobotId) -> String {
        self.robot(i, "torques")
    }
    pub fn message(&self, i: RobotId) -> String {
        self.robot(i, "message")
    }
    pub fn error(&self, i: RobotId) -> String {
        self.robot(i, "error")
    }
    pub fn alive(&self, i: RobotId) -> String {
        self.robot(i, "alive")
    }
    /// Every robot's `what`.
    pub fn every(&self, what: &str) -> String {
        format!("comanip/{}/robot/*/{what}", self.run)
    }
    pub fn plant(&self) -> String {
        format!("comanip/{}/plant", self.run)
    }

    /// The robot a key of this run names (`comanip/<run>/robot/<i>/…`).
    pub fn robot_of(&self, key: &str) -> Option<RobotId> {
        let rest = key.strip_prefix(&format!("comanip/{}/robot/", self.run))?;
        let i: usize = rest.split('/').next()?.parse().ok()?;
        i.checked_sub(1).map(RobotId)
    }
}

/// A Zenoh session's configuration: `mode` (`router` for the plant, `client` for an agent),
/// its listen and connect endpoints, no multicast scouting (only the endpoints given are
/// used: nothing leaves the machine unless an endpoint says so). A client keeps trying its
/// endpoints for `connect_wait` (an agent may start before its plant).
pub fn config(
    mode: &str,
    listen: &[String],
    connect: &[String],
    connect_wait: std::time::Duration,
) -> Result<zenoh::Config, String> {
    let mut c = zenoh::Config::default();
    let json = |v: &[String]| serde_json::to_string(v).unwrap_or_else(|_| "[]".into());
    let wait_ms = connect_wait.as_millis().min(i64::MAX as u128);
    for (key, value) in [
        ("mode", format!("\"{mode}\"")),
        ("scouting/multicast/enabled", "false".into()),
        ("listen/endpoints", json(listen)),
        ("connect/endpoints", json(connect)),
        (
            "connect/timeout_ms",
            format!("{{ router: -1, peer: -1, client: {wait_ms} }}"),
        ),
        (
            "connect/retry",
            "{ period_init_ms: 100, period_max_ms: 1000, period_increase_factor: 2 }".into(),
        ),
    ] {
        c.insert_json5(key, &value)
            .map_err(|e| format!("zenoh configuration `{key}` = {value}: {e}"))?;
    }
    Ok(c)
}

/// FNV-1a of the scene as an agent uses it (every key but `name`, `duration_s` and
/// `record`): a plant refuses an agent built from another scene.
pub fn fingerprint(scene: &Scene) -> u64 {
    let mut table = match toml::Value::try_from(scene) {
        Ok(toml::Value::Table(t)) => t,
        _ => Default::default(),
    };
    for k in ["name", "duration_s", "record"] {
        table.remove(k);
    }
    let text = toml::to_string(&table).unwrap_or_default();
    text.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
    })
}

/// How a process encodes what it publishes (`--wire`). Every decoder reads both, by the
/// sample's Zenoh encoding, so a process of either kind can join a run of the other.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum Wire {
    /// postcard: compact, every f64 bit-exact (the Rust processes' default).
    #[default]
    Postcard,
    /// JSON, Zenoh encoding `application/json`: self-describing, for agents in other languages
    /// (docs/deployment.md); every f64 is written as its shortest round-trip text, so it too
    /// reads back bit for bit.
    Json,
}

impl Wire {
    /// The Zenoh encoding its samples carry.
    pub fn encoding(self) -> Encoding {
        match self {
            Wire::Postcard => Encoding::ZENOH_BYTES,
            Wire::Json => Encoding::APPLICATION_JSON,
        }
    }

    /// The `--wire` value that selects it.
    pub fn name(self) -> &'static str {
        match self {
            Wire::Postcard => "postcard",
            Wire::Json => "json",
        }
    }
}

/// Encodes a payload.
pub fn encode<T: Serialize>(value: &T, wire: Wire) -> Vec<u8> {
    // Neither can fail on these types (no maps with non-string keys, no unsized data); JSON
    // writes a non-finite f64 as `null`, which the reader then refuses by name.
    match wire {
        Wire::Postcard => postcard::to_allocvec(value).unwrap_or_default(),
        Wire::Json => serde_json::to_vec(value).unwrap_or_default(),
    }
}

/// Decodes a payload by its sample's encoding, naming what it should have been.
pub fn decode<T: serde::de::DeserializeOwned>(
    bytes: &[u8],
    encoding: &Encoding,
    what: &str,
) -> Result<T, String> {
    if *encoding == Encoding::APPLICATION_JSON {
        return serde_json::from_slice(bytes).map_err(|e| {
            let text = String::from_utf8_lossy(bytes);
            let non_finite = ["NaN", "Infinity"].iter().any(|t| text.contains(t))
                || e.to_string().contains("null, expected f64");
            let hint = if non_finite {
                " — NaN and infinities are not JSON numbers: a value that is not finite"
            } else {
                ""
            };
            format!("a {what} in JSON that does not parse ({e}){hint}")
        });
    }
    postcard::from_bytes(bytes).map_err(|e| format!("a {what} that does not parse ({e})"))
}
