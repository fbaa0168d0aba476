//! Shared helpers of the integration tests.
#![allow(dead_code)]

pub mod figures;

use std::path::PathBuf;

use comanip::math::{Iso3, Quat, Vec3};
use comanip::model::Model;
use comanip::scene::Scene;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn model() -> Model {
    Model::from_urdf_file(&repo().join("assets/urdf/mobile_smart_six.urdf")).expect("URDF loads")
}

pub fn hold_scene(overrides: &[&str]) -> Scene {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Scene::load(&repo().join("scenes/hold.toml"), &o).expect("paper scene is valid")
}

/// A non-trivial root placement.
pub fn placement() -> Iso3 {
    Iso3::from_parts(
        Vec3::new(1.3, -0.7, 0.0).into(),
        Quat::from_axis_angle(&Vec3::z_axis(), 0.8),
    )
}

/// Random (q, q̇, q̈) within the joint limits (revolute within ±π), seeded.
pub fn random_state(model: &Model, seed: u64) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let q = model
        .joints
        .iter()
        .map(|j| rng.random_range(j.lower.max(-3.0)..j.upper.min(3.0)))
        .collect();
    let qd = (0..model.ndof())
        .map(|_| rng.random_range(-1.5..1.5))
        .collect();
    let qdd = (0..model.ndof())
        .map(|_| rng.random_range(-3.0..3.0))
        .collect();
    (q, qd, qdd)
}

/// A fresh, empty output directory under the target dir.
pub fn out_dir(name: &str) -> PathBuf {
    let d = repo().join("target").join("test-runs").join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("create test output dir");
    d
}

/// metrics.csv as (header, rows).
pub struct Metrics {
    pub header: Vec<String>,
    pub rows: Vec<Vec<f64>>,
}

impl Metrics {
    pub fn read(path: &std::path::Path) -> Metrics {
        let text = std::fs::read_to_string(path).expect("metrics.csv");
        let mut lines = text.lines();
        let header = lines
            .next()
            .unwrap()
            .split(',')
            .map(str::to_owned)
            .collect();
        let rows = lines
            .map(|l| {
                l.split(',')
                    .map(|v| v.parse::<f64>().expect("a number"))
                    .collect()
            })
            .collect();
        Metrics { header, rows }
    }

    pub fn column(&self, name: &str) -> Vec<f64> {
        let k = self
            .header
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("no column {name}"));
        self.rows.iter().map(|r| r[k]).collect()
    }

    pub fn time(&self) -> Vec<f64> {
        self.column("time_s")
    }
}

/// Runs the paper scene with overrides into target/test-runs/<name>; returns summary and metrics.
pub fn run_hold(name: &str, overrides: &[&str]) -> (comanip::run::Summary, Metrics) {
    run_scene(hold_scene(overrides), name)
}

/// `scenes/paper.toml` (the paper's study) with overrides, run into `out_dir(name)`.
#[allow(dead_code)]
/// `scenes/paper.toml` with overrides.
pub fn run_paper_scene(overrides: &[&str]) -> Scene {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Scene::load(&repo().join("scenes/paper.toml"), &o).expect("paper scene is valid")
}

pub fn run_paper(name: &str, overrides: &[&str]) -> (comanip::run::Summary, Metrics) {
    run_scene(run_paper_scene(overrides), name)
}

/// `scenes/paper.toml` as it is, run once per test binary and shared by the tests that read it
/// (the study's findings, and the baselines of the adaptation and human-share comparisons).
#[allow(dead_code)]
pub fn paper_default() -> &'static (comanip::run::Summary, Metrics) {
    static RUN: std::sync::OnceLock<(comanip::run::Summary, Metrics)> = std::sync::OnceLock::new();
    RUN.get_or_init(|| run_paper("paper_default", &[]))
}

/// Runs a scene into `out_dir(name)` with metrics and without a recording; the directory is
/// removed once read (see [`discard`]).
pub fn run_scene(scene: Scene, name: &str) -> (comanip::run::Summary, Metrics) {
    let (s, m, dir) = run_scene_kept(scene, name);
    discard(&dir);
    (s, m)
}

/// As [`run_scene`], keeping the run's directory (returned) for a test that reads its files.
pub fn run_scene_kept(scene: Scene, name: &str) -> (comanip::run::Summary, Metrics, PathBuf) {
    let dir = out_dir(name);
    let outputs = comanip::record::Outputs::new(&dir, false, true);
    let s = comanip::run::run(&scene, &outputs, &comanip::run::RunOptions::default()).expect("run");
    let m = Metrics::read(outputs.metrics.as_ref().unwrap());
    (s, m, dir)
}

/// Removes a test's output directory once the test has read it: a 20 s run's metrics.csv is
/// 66 MB and CI's disk is shared. `COMANIP_KEEP_TEST_RUNS=1` keeps them for inspection.
pub fn discard(dir: &std::path::Path) {
    if std::env::var_os("COMANIP_KEEP_TEST_RUNS").is_none() {
        let _ = std::fs::remove_dir_all(dir);
    }
}

/// Steps the hold scene (with overrides) `ticks` times with the production tick
/// ([`comanip::sim::Simulation::tick_observed`]: agents, bus, actuation, human, physics); calls
/// `each(tick, world, applied torques, f_h, stepped)` right before every physics step
/// (`stepped = false`) and after it (`true`).
pub fn drive(
    overrides: &[&str],
    ticks: usize,
    mut each: impl FnMut(usize, &comanip::world::World, &[nalgebra::DVector<f64>], &Vec3, bool),
) {
    let scene = hold_scene(overrides);
    let mut sim = comanip::sim::Simulation::new(&scene, false).expect("scene builds");
    for tick in 0..ticks {
        let mut torques = vec![];
        let mut f_h = Vec3::zeros();
        let report = sim
            .tick_observed(|w, tau| {
                torques = tau.to_vec();
                f_h = w.state().human_wrench.fixed_rows::<3>(0).into_owned();
                each(tick, w, tau, &f_h, false);
            })
            .expect("finite torques");
        assert_eq!(report.step_error, None, "tick {tick}");
        each(tick, &sim.world, &torques, &f_h, true);
    }
}

/// The pinned Rerun SDK that reads recordings back: its own reader and `rerun rrd verify` are
/// the independent check of every `.rrd` the tests write.
pub const RERUN_SDK: &str = "rerun-sdk[datafusion]==0.36.3";

/// A Python interpreter with [`RERUN_SDK`] installed: a virtual environment under cargo's
/// target directory (`target/tmp/rerun-sdk-0.36.3`), made on first use with `python3 -m venv`
/// and pip (about 25 s and 1 GB from PyPI), reused afterwards. It never falls back to a skip:
/// if the environment cannot be made, the test fails with a message naming the package.
pub fn rerun_python() -> PathBuf {
    static READY: std::sync::OnceLock<Result<PathBuf, String>> = std::sync::OnceLock::new();
    READY
        .get_or_init(|| {
            python_env(
                "rerun-sdk-0.36.3",
                &[RERUN_SDK],
                "the tests read .rrd files back with it",
            )
        })
        .clone()
        .unwrap_or_else(|e| panic!("{e}"))
}

/// Runs `cmd`; its output in the error when it fails.
pub fn run_checked(cmd: &mut std::process::Command, what: &str) -> Result<(), String> {
    let out = cmd
        .output()
        .map_err(|e| format!("{what}: could not start it ({e})"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "{what} failed:\n{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        ))
    }
}

/// The Python of a virtual environment `target/tmp/<name>` with `packages` (pinned pip
/// requirements) installed: made on first use (`python3 -m venv` + pip), reused while its
/// marker file lists the same packages. `why` says what the tests need them for.
pub fn python_env(name: &str, packages: &[&str], why: &str) -> Result<PathBuf, String> {
    use std::process::Command;
    let venv = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let python = venv.join("bin").join("python");
    // Written only after a complete install, so an interrupted one is redone.
    let marker = venv.join(".comanip-installed");
    let wanted = packages.join("\n");
    if std::fs::read_to_string(&marker).is_ok_and(|s| s.trim() == wanted) {
        return Ok(python);
    }
    eprintln!(
        "provisioning {} into {} (first test run only; from PyPI)",
        packages.join(" "),
        venv.display()
    );
    let _ = std::fs::remove_dir_all(&venv);
    run_checked(
        Command::new("python3").args(["-m", "venv"]).arg(&venv),
        "python3 -m venv (the tests need Python 3 with its venv module)",
    )?;
    run_checked(
        Command::new(&python)
            .args([
                "-m",
                "pip",
                "install",
                "--quiet",
                "--disable-pip-version-check",
            ])
            .args(packages),
        &format!(
            "pip install {} ({why}; is PyPI reachable?)",
            packages.join(" ")
        ),
    )?;
    std::fs::write(&marker, wanted).map_err(|e| format!("{}: {e}", marker.display()))?;
    Ok(python)
}
