//! `cargo bench`: the closed loop's µs per tick by phase and real-time factor for N = 3, 6, 12
//! (the same as `comanip bench`). Prints measurements; asserts nothing.

fn main() -> anyhow::Result<()> {
    let scene = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/paper.toml");
    comanip::bench::run_bench(
        &scene,
        5.0,
        &[3, 6, 12],
        true,
        &[],
        comanip::bench::BenchAgents::InProcess,
    )
}
