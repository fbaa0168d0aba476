//! The Python package (issue 15): built from `python/` with maturin into a virtual environment
//! of its own (`target/tmp/python-env`, pinned maturin, numpy, pytest, Ray, Zenoh, pandas and matplotlib from PyPI, made
//! on first use), then its pytest suite `python/tests` against the CLI built by this same
//! `cargo test` (`COMANIP_BIN`). The package builds with the release profile into this
//! target directory, so it compiles only the binding on top of what the tests already built.

mod common;

use std::process::Command;

/// Pinned, so a test run is repeatable (the versions measured here).
const PACKAGES: [&str; 7] = [
    "maturin==1.16.0",
    "numpy==2.4.6",
    "pytest==9.2.0",
    "ray==2.60.1",
    // the Zenoh agent in Python (python/examples/zenoh_agent.py), the Rust crate's version
    "eclipse-zenoh==1.10.2",
    // for the Python page's example (docs/python.md)
    "pandas==3.1.2",
    "matplotlib==3.11.2",
];

#[test]
fn python_package_builds_and_its_tests_pass_against_the_cli() {
    let python = common::python_env(
        "python-env",
        &PACKAGES,
        "the Python package's build and tests",
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let bin = python.parent().expect("venv bin").to_owned();
    // maturin's build backend runs the `maturin` and `cargo` of PATH.
    let path = format!(
        "{}:{}",
        bin.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let repo = common::repo();
    let t = std::time::Instant::now();
    let mut pip = Command::new(&python);
    // The nested cargo must see the environment of a plain `cargo build`: cargo gives a test
    // CARGO_MANIFEST_DIR, CARGO_PKG_* and more, and build scripts that watch them (ring's
    // watches CARGO_MANIFEST_DIR) would be rebuilt, then rebuilt again by the next
    // `cargo test` (measured: ring, rerun and comanip, 40 s each way).
    for (k, _) in std::env::vars() {
        if k == "CARGO" || (k.starts_with("CARGO_") && k != "CARGO_HOME") {
            pip.env_remove(k);
        }
    }
    common::run_checked(
        pip.args([
            "-m",
            "pip",
            "install",
            "--quiet",
            "--disable-pip-version-check",
            "--no-build-isolation",
            "--no-deps",
            "--force-reinstall",
        ])
        .arg(repo.join("python"))
        .env("PATH", &path)
        .env("CARGO_TARGET_DIR", repo.join("target")),
        "pip install ./python (maturin)",
    )
    .unwrap_or_else(|e| panic!("{e}"));
    println!("pip install ./python: {:.1} s", t.elapsed().as_secs_f64());
    let out = Command::new(&python)
        .args(["-m", "pytest", "-q", "-s", "-p", "no:cacheprovider"])
        .arg(repo.join("python/tests"))
        .env("PATH", &path)
        .env("COMANIP_BIN", env!("CARGO_BIN_EXE_comanip"))
        .env("COMANIP_REPO", &repo)
        .env("RAY_USAGE_STATS_ENABLED", "0")
        .current_dir(std::env::temp_dir())
        .output()
        .expect("python -m pytest starts");
    println!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "the Python package's tests failed");
}
