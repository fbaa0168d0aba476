//! `comanip._comanip`: the Rust core behind the Python package (`python/comanip/`).
//!
//! Thin on purpose: every function takes what the CLI takes (a scene path or text, `key=value`
//! overrides in `--set` syntax) and returns plain data (JSON text, names, little-endian f64
//! bytes); the Python side turns them into dicts and numpy arrays, and drives Ray. Runs
//! release the GIL, so Python threads simulate in parallel; a run polls for Ctrl-C every
//! 50 ms and stops at the next tick, its files closed, before `KeyboardInterrupt` is raised.

mod law;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use comanip::record::Outputs;
use comanip::record::sink::{MemorySink, MetricsTable, Sink};
use comanip::run::{RunOptions, run_with_sinks};
use comanip::scene::Scene;
use pyo3::exceptions::{PyOSError, PyRuntimeError};
use pyo3::prelude::*;
use pyo3::types::PyBytes;

pyo3::create_exception!(
    _comanip,
    SceneError,
    pyo3::exceptions::PyValueError,
    "A scene that does not load or validate: the message names the file, the key and what was expected, as the CLI's does."
);

fn scene_error(e: impl std::fmt::Display) -> PyErr {
    SceneError::new_err(e.to_string())
}

/// Loads and validates a scene the way `comanip check` does (every grasp reachable).
fn load_checked(scene: &Path, overrides: &[String]) -> PyResult<Scene> {
    let s = Scene::load(scene, overrides).map_err(scene_error)?;
    comanip::setup::check(&s).map_err(scene_error)?;
    Ok(s)
}

/// The resolved scene as JSON (all defaults filled in); raises `SceneError`.
#[pyfunction]
fn check(scene: PathBuf, overrides: Vec<String>) -> PyResult<String> {
    let s = load_checked(&scene, &overrides)?;
    serde_json::to_string(&s).map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// Runs `f` on a thread of its own with the GIL released, polling for Ctrl-C; on an
/// interrupt sets `stop`, waits for `f` to end (a run ends at its next tick), and raises.
fn detached<T: Send + 'static>(
    py: Python<'_>,
    stop: Arc<AtomicBool>,
    f: impl FnOnce() -> T + Send + 'static,
) -> PyResult<T> {
    let handle = std::thread::spawn(f);
    loop {
        let finished = py.detach(|| {
            for _ in 0..50 {
                if handle.is_finished() {
                    return true;
                }
                std::thread::sleep(Duration::from_millis(1));
            }
            false
        });
        if finished {
            break;
        }
        if let Err(e) = py.check_signals() {
            stop.store(true, Ordering::Relaxed);
            let _ = py.detach(|| handle.join());
            return Err(e);
        }
    }
    handle
        .join()
        .map_err(|_| PyRuntimeError::new_err("the simulation thread panicked"))
}

/// Refuses a non-empty `dir` unless `force` (the CLI's rule and message, with Python's
/// words); creates it otherwise. Raises `OSError`.
#[pyfunction]
fn prepare_out_dir(dir: PathBuf, force: bool) -> PyResult<()> {
    comanip::record::prepare_out_dir(
        &dir,
        force,
        "pass force=True to replace its files or out= to choose another",
    )
    .map_err(|e| PyOSError::new_err(format!("{e:#}")))
}

/// Runs a scene. Returns (summary JSON, the metrics' column names, each column as little-endian
/// f64 bytes). With `out`, writes `summary.json`, and `metrics.csv`/`run.rrd` as the scene's
/// `record` asks (with `record` false: neither); `force` replaces a non-empty `out`.
///
/// `agents` maps robots (1-based) to Python laws (objects with `step`): they run those robots,
/// under a law name registered for this run alone; the other robots run the scene's `team.law`.
#[pyfunction]
#[pyo3(signature = (scene, overrides, out=None, record=true, force=false, agents=None))]
fn run(
    py: Python<'_>,
    scene: PathBuf,
    overrides: Vec<String>,
    out: Option<PathBuf>,
    record: bool,
    force: bool,
    agents: Option<BTreeMap<usize, Py<PyAny>>>,
) -> PyResult<(String, Vec<String>, Vec<Py<PyBytes>>)> {
    let mut s = Scene::load(&scene, &overrides).map_err(scene_error)?;
    let _registered = match agents {
        Some(agents) if !agents.is_empty() => {
            Some(python_laws(&mut s, &scene, &overrides, agents)?)
        }
        _ => None,
    };
    let outputs = match &out {
        Some(dir) => {
            prepare_out_dir(dir.clone(), force)?;
            Outputs::new(dir, record && s.record.rrd, record && s.record.metrics)
        }
        None => Outputs::none(),
    };
    let stop = Arc::new(AtomicBool::new(false));
    let opts = RunOptions {
        stop: Some(stop.clone()),
        ..RunOptions::default()
    };
    let table = Arc::new(Mutex::new(MetricsTable::default()));
    let shared = table.clone();
    let result = detached(py, stop, move || {
        let sink: Box<dyn Sink> = Box::new(MemorySink(shared));
        run_with_sinks(&s, &outputs, &opts, vec![sink]).map_err(|e| e.to_string())
    })?;
    let summary = result.map_err(scene_error)?;
    let json =
        serde_json::to_string(&summary).map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    let table = std::mem::take(&mut *table.lock().unwrap_or_else(|e| e.into_inner()));
    let columns = table
        .columns
        .iter()
        .map(|c| {
            let bytes: Vec<u8> = c.iter().flat_map(|v| v.to_le_bytes()).collect();
            PyBytes::new(py, &bytes).unbind()
        })
        .collect();
    if summary.status == comanip::run::RunStatus::Interrupted {
        py.check_signals()?;
    }
    Ok((json, table.names, columns))
}

/// Registers `agents` for this run and selects them: the scene again with `team.law` set to
/// their name (so it is validated with it), the scene's own law kept for the other robots.
/// Refuses a robot outside the team and one whose `[[team.robots]]` entry names its own law.
fn python_laws(
    s: &mut Scene,
    path: &Path,
    overrides: &[String],
    agents: BTreeMap<usize, Py<PyAny>>,
) -> PyResult<law::Registered> {
    let n = s.team.n;
    for &robot in agents.keys() {
        if robot == 0 || robot > n {
            return Err(scene_error(format!(
                "agents: robot {robot} is not in the team of {n} (robots are numbered 1 to {n})"
            )));
        }
        if let Some(own) = s.team.robots.get(robot - 1).and_then(|r| r.law.as_deref()) {
            return Err(scene_error(format!(
                "agents: robot {robot} has its own law ({}: team.robots[{}].law = {own:?}); \
                 remove it to give the robot a Python law",
                s.source,
                robot - 1
            )));
        }
    }
    let registered = law::register(agents, s.team.law.clone()).map_err(scene_error)?;
    let mut all = overrides.to_vec();
    all.push(format!("team.law={:?}", registered.name));
    *s = Scene::load(path, &all).map_err(scene_error)?;
    Ok(registered)
}

/// Builds robot `robot`'s agent (1-based) with `law` as its Python law, exactly as a run of
/// the scene does (so `law.setup(info)` gets what it would in process), for an agent process
/// that joins an `--agents external` run (docs/deployment.md): returns the scene's
/// fingerprint as the plant computes it (`deploy::fingerprint`), its seed, and the graph's
/// delay [ticks] and loss probability (the lock-step inbox rule). Raises `SceneError`.
#[pyfunction]
fn build_agent(
    scene: PathBuf,
    overrides: Vec<String>,
    robot: usize,
    law: Py<PyAny>,
) -> PyResult<(u64, u64, usize, f64)> {
    let mut s = Scene::load(&scene, &overrides).map_err(scene_error)?;
    let fingerprint = comanip::deploy::fingerprint(&s);
    let _registered = python_laws(&mut s, &scene, &overrides, BTreeMap::from([(robot, law)]))?;
    comanip::setup::agent_of(&s, comanip::team::RobotId(robot - 1)).map_err(scene_error)?;
    Ok((
        fingerprint,
        s.seed,
        s.graph.delay_ticks,
        s.graph.loss_probability,
    ))
}

/// Whether the message robot `sender` sends at `sent_tick` is lost on its way to robot
/// `receiver` (both 1-based), with loss probability `p`: the draw the in-process bus and
/// every agent make alike (`seeds::message_lost`).
#[pyfunction]
fn message_lost(
    seed: u64,
    sender: usize,
    receiver: usize,
    sent_tick: u64,
    p: f64,
) -> PyResult<bool> {
    if sender == 0 || receiver == 0 {
        return Err(pyo3::exceptions::PyValueError::new_err(
            "robots are 1-based (1 to N)",
        ));
    }
    Ok(comanip::seeds::message_lost(
        seed,
        sender - 1,
        receiver - 1,
        sent_tick,
        p,
    ))
}

/// The points of a sweep, every one checked before any runs (as `comanip sweep` does):
/// a list of (overrides of the point, its output folder). Raises `SceneError`.
#[pyfunction]
fn sweep_points(
    scene: PathBuf,
    grid: Vec<(String, Vec<String>)>,
    overrides: Vec<String>,
    out: PathBuf,
) -> PyResult<Vec<(Vec<String>, PathBuf)>> {
    let axes = grid_axes(grid);
    let pts = comanip::sweep::prepare(&scene, &axes, &overrides, &out)
        .map_err(|e| scene_error(format!("{e:#}")))?;
    Ok(pts.into_iter().map(|p| (p.overrides, p.dir)).collect())
}

/// Runs a whole sweep on this machine's cores (rayon, as `comanip sweep`), the GIL released;
/// writes `out/sweep.csv` and returns its rows, header first.
#[pyfunction]
fn sweep_local(
    py: Python<'_>,
    scene: PathBuf,
    grid: Vec<(String, Vec<String>)>,
    overrides: Vec<String>,
    out: PathBuf,
) -> PyResult<Vec<Vec<String>>> {
    let axes = grid_axes(grid);
    let keys: Vec<String> = axes.iter().map(|a| a.key.clone()).collect();
    let stop = Arc::new(AtomicBool::new(false));
    let results = detached(py, stop, move || {
        comanip::sweep::run_sweep(&scene, &axes, &overrides, &out).map_err(|e| format!("{e:#}"))
    })?
    .map_err(scene_error)?;
    let rows: Vec<(Vec<String>, serde_json::Value)> = results
        .into_iter()
        .map(|(p, s)| (p, serde_json::to_value(&s).unwrap_or_default()))
        .collect();
    Ok(comanip::sweep::table(&keys, &rows))
}

fn grid_axes(grid: Vec<(String, Vec<String>)>) -> Vec<comanip::sweep::GridAxis> {
    grid.into_iter()
        .map(|(key, values)| comanip::sweep::GridAxis { key, values })
        .collect()
}

/// Runs one sweep point into its folder: the scene from its text (so that a worker on another
/// machine needs no copy of the file; `file` names it in messages, relative paths resolve
/// against `base_dir`). Returns the summary JSON.
#[pyfunction]
fn run_point(
    py: Python<'_>,
    text: String,
    file: String,
    base_dir: PathBuf,
    overrides: Vec<String>,
    dir: PathBuf,
) -> PyResult<String> {
    let name = Path::new(&file)
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "scene".into());
    let scene =
        Scene::from_toml_str(&text, &file, &name, base_dir, &overrides).map_err(scene_error)?;
    let point = comanip::sweep::SweepPoint {
        overrides,
        scene,
        dir,
    };
    let stop = Arc::new(AtomicBool::new(false));
    let summary = detached(py, stop, move || {
        comanip::sweep::run_point(&point).map_err(|e| format!("{e:#}"))
    })?
    .map_err(PyRuntimeError::new_err)?;
    serde_json::to_string(&summary).map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// The sweep table, header first, from (point overrides, summary JSON or None) in grid
/// order: the rows of the CLI's `sweep.csv`, cell for cell.
#[pyfunction]
fn sweep_table(
    keys: Vec<String>,
    results: Vec<(Vec<String>, String)>,
) -> PyResult<Vec<Vec<String>>> {
    let rows: Vec<(Vec<String>, serde_json::Value)> = results
        .into_iter()
        .map(|(p, json)| {
            serde_json::from_str(&json)
                .map(|v| (p, v))
                .map_err(|e| PyRuntimeError::new_err(format!("summary JSON: {e}")))
        })
        .collect::<PyResult<_>>()?;
    Ok(comanip::sweep::table(&keys, &rows))
}

#[pymodule]
fn _comanip(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("SceneError", m.py().get_type::<SceneError>())?;
    m.add_class::<law::Sensors>()?;
    m.add_class::<law::Message>()?;
    m.add_class::<law::RobotModel>()?;
    m.add_function(wrap_pyfunction!(check, m)?)?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(sweep_points, m)?)?;
    m.add_function(wrap_pyfunction!(run_point, m)?)?;
    m.add_function(wrap_pyfunction!(sweep_local, m)?)?;
    m.add_function(wrap_pyfunction!(prepare_out_dir, m)?)?;
    m.add_function(wrap_pyfunction!(sweep_table, m)?)?;
    m.add_function(wrap_pyfunction!(build_agent, m)?)?;
    m.add_function(wrap_pyfunction!(message_lost, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
