//! # comanip
//!
//! Simulator and distributed controllers for a human operator who co-manipulates one object
//! with a team of mobile manipulators (Lippi & Marino, *Human multi-robot physical
//! interaction: a distributed framework*, J. Intell. Robot. Syst. 2021).
//!
//! Layout (docs/architecture.md, "Principles"): [`scene`] (validated TOML), [`model`] (the robot's
//! own model from its URDF), [`world`] (rapier: robots, object, grasps, human, sensors),
//! [`control`] (agents and the bus), [`sim`] (the tick, [`sim::Simulation::tick`], and the
//! summary), [`record`] (Rerun `.rrd`, metrics), [`run`] (the run loop).

// `comanip::…` paths resolve inside the crate too: the baseline of `examples/impedance` is
// compiled here from the example's own file.
extern crate self as comanip;

pub mod analytic;
pub mod baselines;
pub mod bench;
pub mod checks;
pub mod choice;
pub mod cli;
pub mod comparison;
pub mod control;
pub mod deploy;
pub mod math;
pub mod matrix;
pub mod model;
pub mod record;
pub mod run;
pub mod scene;
pub mod seeds;
pub mod setup;
pub mod sim;
pub mod sweep;
pub mod team;
pub mod world;

/// Writes `args` (and a newline, with `newline`) to stdout. A closed pipe (`comanip bench |
/// head -3`) ends the process quietly with status 0, as command-line tools do, instead of the
/// panic of `println!`; any other write error ends it with status 1 and one message.
pub fn stdout_write(args: std::fmt::Arguments, newline: bool) {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    let written = if newline {
        writeln!(out, "{args}")
    } else {
        write!(out, "{args}")
    };
    if let Err(e) = written.and_then(|_| out.flush()) {
        if e.kind() == std::io::ErrorKind::BrokenPipe {
            std::process::exit(0);
        }
        eprintln!("error: writing to stdout: {e}");
        std::process::exit(1);
    }
}

/// `println!` through [`stdout_write`].
#[macro_export]
macro_rules! outln {
    ($($arg:tt)*) => { $crate::stdout_write(format_args!($($arg)*), true) };
}

/// `print!` through [`stdout_write`].
#[macro_export]
macro_rules! out {
    ($($arg:tt)*) => { $crate::stdout_write(format_args!($($arg)*), false) };
}
