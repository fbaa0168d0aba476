//! The controllers: one [`Agent`] per robot, talking only through the [`Bus`] along the
//! communication [`Graph`].

pub mod adaptive;
pub mod agent;
pub mod bus;
pub mod care;
pub mod graph;
pub mod hold;
pub mod human_rls;
pub mod laws;
pub mod lqt;
pub mod network;
pub mod reference;
pub mod robot_agent;
pub mod shared_control;
pub mod tracking;
pub mod trajectory_observer;
pub mod wrench_observer;
pub mod wrench_tree;

pub use agent::{Agent, Belief, LocalSensors, Message, Oracle, Telemetry};
pub use bus::Bus;
pub use graph::{Graph, RobotId};
