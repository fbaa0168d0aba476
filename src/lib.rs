//! # comanip
//!
//! Simulator and distributed controllers for a human operator who co-manipulates one object
//! with a team of mobile manipulators (Lippi & Marino, *Human multi-robot physical
//! interaction: a distributed framework*, J. Intell. Robot. Syst. 2021).
//!
//! Layout (DESIGN.md §1): [`scene`] (validated TOML), [`model`] (the robot's own model from
//! its URDF), [`world`] (rapier: robots, object, grasps, human, sensors), [`control`] (agents
//! and the bus), [`record`] (Rerun `.rrd`, metrics, summary), [`run`] (the tick).

pub mod analytic;
pub mod bench;
pub mod control;
pub mod math;
pub mod model;
pub mod record;
pub mod run;
pub mod scene;
pub mod sweep;
pub mod world;
