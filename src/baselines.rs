//! The baselines a scene selects beside the paper's law (`team.law`, docs/controllers.md): the
//! decentralized impedance law, and the centralized upper bound ([`crate::sim::centralized`]).

/// The decentralized Cartesian impedance law: the file of `examples/impedance`, which uses
/// only the public API, compiled here so that the command line knows it.
#[path = "../examples/impedance/law.rs"]
pub mod impedance;
