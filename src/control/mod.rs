//! The controllers: one [`Agent`] per robot, talking only through the [`Bus`] along the
//! communication [`Graph`].

pub mod agent;
pub mod bus;
pub mod graph;
pub mod hold;

pub use agent::{Agent, AgentOutput, LocalSensors, Message, RobotSetup};
pub use bus::Bus;
pub use graph::{Graph, RobotId};
