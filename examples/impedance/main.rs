//! A law of your own, from outside comanip: the decentralized Cartesian impedance law of
//! `law.rs`, registered as `my_impedance` before comanip's command line runs, so that any
//! scene can select it (docs/controllers.md):
//!
//!   cargo run --release --example impedance -- run scenes/paper.toml --set team.law=my_impedance
//!
//! Every command of `comanip` works here (`check`, `run`, `sweep`, `--agents processes`: an
//! agent process is this executable again, which registers the law again).

mod law;

fn main() {
    if let Err(e) = comanip::control::laws::register("my_impedance", |input| {
        law::Impedance::new(input).map(|a| Box::new(a) as Box<dyn comanip::control::agent::Agent>)
    }) {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
    comanip::cli::main();
}
