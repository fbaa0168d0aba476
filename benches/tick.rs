//! `cargo bench`: the closed loop's µs per tick by phase and real-time factor for N = 3, 6, 12
//! (the same as `comanip bench`). Prints measurements; asserts nothing.

fn main() -> anyhow::Result<()> {
    let scene = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/paper.toml");
    comanip::bench::run_bench(
        &scene,
        &comanip::bench::BenchOptions {
            seconds: 5.0,
            teams: vec![3, 6, 12],
            record: true,
            set: vec![],
            agents: comanip::bench::BenchAgents::InProcess,
            json: None,
        },
    )
}
