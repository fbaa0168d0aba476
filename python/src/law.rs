//! Python laws: `comanip.run(scene, agents={robot: law})` runs a Python object's `step` as a
//! robot's law (docs/controllers.md, "Writing one in Python"). Each object becomes an
//! [`Agent`] of the run's ordinary host, so it hears only its graph neighbours, through the
//! scene's delay and loss, and its torques and message are checked like any law's.
//!
//! Per tick the law gets a [`Sensors`] (its robot's own sensors, numpy arrays) and its inbox
//! (a list of [`Message`]), and returns its torques, or `(torques, payload)`. An exception
//! stops the run as `failed`, naming the robot, the tick and the traceback.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};

use comanip::control::agent::{Agent, Belief, Message as RustMessage};
use comanip::control::laws::{self, LawFailure, LawInput};
use comanip::control::robot_agent::RobotAgent;
use nalgebra::DVector;
use numpy::{PyArray1, PyArray2, PyReadonlyArray1};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

/// What a robot's sensors read at a tick: its own joints and grasp, nothing of the others.
#[pyclass(frozen, module = "comanip")]
pub struct Sensors {
    /// The robot, 1-based (as in the paper).
    #[pyo3(get)]
    robot: usize,
    #[pyo3(get)]
    tick: u64,
    /// Time of the tick [s].
    #[pyo3(get)]
    time_s: f64,
    /// Joint positions and velocities (the URDF's actuated joints, in its order) [m, rad],
    /// [m/s, rad/s], shape (n,).
    #[pyo3(get)]
    q: Py<PyArray1<f64>>,
    #[pyo3(get)]
    qd: Py<PyArray1<f64>>,
    /// h_i: the wrench this robot applies on the object at Σ_h, world [N; N·m], shape (6,).
    #[pyo3(get)]
    grasp_wrench: Py<PyArray1<f64>>,
}

/// One message from a graph neighbour, as sent `graph.delay_ticks` earlier.
#[pyclass(frozen, module = "comanip")]
pub struct Message {
    /// The sender, 1-based (stamped by the bus, not by the sender).
    #[pyo3(get)]
    sender: usize,
    #[pyo3(get)]
    sent_tick: u64,
    /// The sender's pose of Σ_h through its own chain, world: position [m], shape (3,), and
    /// orientation as a unit quaternion (x, y, z, w), shape (4,).
    #[pyo3(get)]
    position: Py<PyArray1<f64>>,
    #[pyo3(get)]
    orientation: Py<PyArray1<f64>>,
    /// Its twist of Σ_h [v; ω], world [m/s; rad/s], shape (6,).
    #[pyo3(get)]
    twist: Py<PyArray1<f64>>,
    /// The paper's fields (None from a law that does not send them): ^jĥ_h [N; N·m], shape (6,);
    /// the first consensus stage's output, shape (6,); ^jχ̂_v = [x_v; ẋ_v; ẍ_v], shape (3, 6),
    /// valid at `chi_valid_tick`.
    #[pyo3(get)]
    human_wrench: Option<Py<PyArray1<f64>>>,
    #[pyo3(get)]
    consensus_first_stage: Option<Py<PyArray1<f64>>>,
    #[pyo3(get)]
    chi_v: Option<Py<PyArray2<f64>>>,
    #[pyo3(get)]
    chi_valid_tick: u64,
    /// A law's own numbers, at most 64, shape (k,).
    #[pyo3(get)]
    payload: Py<PyArray1<f64>>,
}

fn array<'py>(py: Python<'py>, v: &[f64]) -> Py<PyArray1<f64>> {
    PyArray1::from_slice(py, v).unbind()
}

impl Message {
    fn from_rust(py: Python<'_>, m: &RustMessage) -> Message {
        let q = m.pose.rotation.coords;
        Message {
            sender: m.from.0 + 1,
            sent_tick: m.sent_tick,
            position: array(py, m.pose.translation.vector.as_slice()),
            orientation: array(py, q.as_slice()),
            twist: array(py, m.twist.as_slice()),
            human_wrench: m.human_wrench.map(|w| array(py, w.as_slice())),
            consensus_first_stage: m.consensus_first_stage.map(|w| array(py, w.as_slice())),
            chi_v: m.chi_v.map(|chi| {
                let rows: Vec<Vec<f64>> = chi.iter().map(|r| r.as_slice().to_vec()).collect();
                PyArray2::from_vec2(py, &rows)
                    .expect("three rows of six")
                    .unbind()
            }),
            chi_valid_tick: m.chi_valid_tick,
            payload: array(py, &m.payload),
        }
    }
}

/// What a `step` returned: the torques, the payload, and the signal values if it gave them.
type StepOutput = (Vec<f64>, Vec<f64>, Option<Vec<f64>>);

/// A Python object's `step` as a robot's law.
struct PythonLaw {
    law: Py<PyAny>,
    belief: Belief,
    /// Its declared signals (its `signals` attribute after `setup`) and their last values.
    signals: Vec<(String, f64)>,
}

/// The text of a Python exception with its traceback, as Python prints it.
fn traceback(py: Python<'_>, e: &PyErr) -> String {
    let formatted = py
        .import("traceback")
        .and_then(|tb| {
            tb.call_method1(
                "format_exception",
                (e.get_type(py), e.value(py), e.traceback(py)),
            )
        })
        .and_then(|lines| lines.extract::<Vec<String>>());
    match formatted {
        Ok(lines) => lines.concat().trim_end().to_owned(),
        Err(_) => e.to_string(),
    }
}

/// Stops the run from inside a law: the host's `catch_unwind` reads a [`LawFailure`] as the
/// run's error (`resume_unwind` runs no panic hook, so nothing else is printed).
fn fail(text: String) -> ! {
    std::panic::resume_unwind(Box::new(LawFailure(text)))
}

impl PythonLaw {
    /// The torques, payload and signal values a `step` returned: a sequence of numbers, or a
    /// pair or a triple of them.
    fn output(ret: &Bound<'_, PyAny>) -> PyResult<StepOutput> {
        let numbers = |v: &Bound<'_, PyAny>| -> PyResult<Vec<f64>> {
            if let Ok(a) = v.extract::<PyReadonlyArray1<f64>>() {
                return Ok(a.as_array().to_vec());
            }
            // A str is a sequence too: refuse it by name rather than by its characters.
            let numbers = if v.is_instance_of::<pyo3::types::PyString>() {
                None
            } else {
                v.extract::<Vec<f64>>().ok()
            };
            numbers.ok_or_else(|| {
                let kind = v
                    .get_type()
                    .name()
                    .map_or_else(|_| "?".to_owned(), |n| n.to_string());
                pyo3::exceptions::PyTypeError::new_err(format!(
                    "step returned a {kind}: expected the robot's joint torques (a 1-D array \
                     or a sequence of numbers), (torques, payload) or (torques, payload, signal values)"
                ))
            })
        };
        if let Ok(t) = ret.cast::<PyTuple>()
            && (t.len() == 2 || t.len() == 3)
        {
            let signals = match t.len() {
                3 => Some(numbers(&t.get_item(2)?)?),
                _ => None,
            };
            return Ok((
                numbers(&t.get_item(0)?)?,
                numbers(&t.get_item(1)?)?,
                signals,
            ));
        }
        Ok((numbers(ret)?, vec![], None))
    }
}

impl Agent for PythonLaw {
    fn step(
        &mut self,
        sensors: &comanip::team::LocalSensors,
        inbox: &[RustMessage],
        torques: &mut DVector<f64>,
    ) -> RustMessage {
        let robot = self.belief.id.0 + 1;
        let (tau, payload, values) = Python::attach(|py| {
            let s = Sensors {
                robot,
                tick: sensors.tick,
                time_s: sensors.time_s,
                q: array(py, sensors.q.as_slice()),
                qd: array(py, sensors.qd.as_slice()),
                grasp_wrench: array(py, sensors.grasp_wrench.as_slice()),
            };
            let messages: Vec<Message> = inbox.iter().map(|m| Message::from_rust(py, m)).collect();
            let result = self
                .law
                .bind(py)
                .call_method1("step", (s, messages))
                .and_then(|ret| Self::output(&ret));
            result
                .unwrap_or_else(|e| fail(format!("its Python law raised:\n{}", traceback(py, &e))))
        });
        match values {
            Some(v) if v.len() == self.signals.len() => {
                for ((_, old), new) in self.signals.iter_mut().zip(v) {
                    *old = new;
                }
            }
            Some(v) => fail(format!(
                "its Python law returned {} signal values for its {} declared signals {:?}",
                v.len(),
                self.signals.len(),
                self.signals
                    .iter()
                    .map(|(n, _)| n.as_str())
                    .collect::<Vec<_>>()
            )),
            None => {}
        }
        // A wrong count is the host's check (it names the count); the vector takes any.
        *torques = DVector::from_vec(tau);
        let frame = self
            .belief
            .operational_frame(sensors.q.as_slice(), sensors.qd.as_slice());
        let mut message = self.belief.pose_message(sensors.tick, &frame);
        message.payload = payload;
        message
    }

    fn telemetry(&self) -> comanip::control::agent::Telemetry {
        comanip::control::agent::Telemetry {
            signals: self.signals.clone(),
            ..Default::default()
        }
    }
}

/// What a law learns of its robot when it is built: passed to its `setup(info)`, if it has one.
fn info<'py>(py: Python<'py>, input: &LawInput) -> PyResult<Bound<'py, PyDict>> {
    let b = input.belief;
    let d = PyDict::new(py);
    d.set_item("robot", b.id.0 + 1)?;
    d.set_item("team_size", b.team_size)?;
    d.set_item("leader", b.leader.0 + 1)?;
    d.set_item("is_leader", b.is_leader)?;
    d.set_item(
        "neighbours",
        b.neighbours.iter().map(|n| n.0 + 1).collect::<Vec<_>>(),
    )?;
    d.set_item("dt_s", b.dt_s)?;
    d.set_item(
        "joint_names",
        b.model
            .joints
            .iter()
            .map(|j| j.name.clone())
            .collect::<Vec<_>>(),
    )?;
    d.set_item(
        "effort_limits",
        array(
            py,
            &b.model.joints.iter().map(|j| j.effort).collect::<Vec<_>>(),
        ),
    )?;
    d.set_item("q_initial", array(py, &b.q_initial))?;
    d.set_item("joint_friction", b.joint_friction)?;
    d.set_item("gravity", array(py, b.gravity.as_slice()))?;
    let object = PyDict::new(py);
    object.set_item("mass_kg", b.object.mass_kg)?;
    object.set_item("com_in_h", array(py, b.object.com_in_h.as_slice()))?;
    d.set_item("object", object)?;
    d.set_item("model", RobotModel { belief: b.clone() })?;
    let g = input.gains;
    let gains = PyDict::new(py);
    gains.set_item("kappa", g.kappa)?;
    gains.set_item("k_s", g.k_s)?;
    gains.set_item("k_p", g.k_p)?;
    gains.set_item("null_damping", g.null_damping)?;
    gains.set_item("hold_kp", array(py, &g.hold_kp))?;
    gains.set_item("hold_kd", array(py, &g.hold_kd))?;
    d.set_item("gains", gains)?;
    Ok(d)
}

/// The registration of one run's Python laws, removed when the run ends.
pub struct Registered {
    pub name: String,
}

impl Drop for Registered {
    fn drop(&mut self) {
        laws::unregister(&self.name);
    }
}

static RUNS: AtomicU64 = AtomicU64::new(0);

/// Registers `agents` (robot, 1-based → Python object) under a name of their own; a robot
/// without an object runs `others`, the law the scene selected for the team.
pub fn register(agents: BTreeMap<usize, Py<PyAny>>, others: String) -> Result<Registered, String> {
    let name = format!(
        "python-{}-{}",
        std::process::id(),
        RUNS.fetch_add(1, Ordering::Relaxed)
    );
    laws::register(&name, move |input: &LawInput| {
        let robot = input.belief.id.0 + 1;
        let Some(law) = agents.get(&robot) else {
            if others == laws::PAPER {
                return Ok(Box::new(RobotAgent::new(
                    input.paper,
                    input.belief.clone(),
                    input.oracle.clone(),
                )) as Box<dyn Agent>);
            }
            let build = laws::builder(&others).ok_or_else(|| format!("no law named {others:?}"))?;
            return build(input);
        };
        Python::attach(|py| {
            let law = law.clone_ref(py);
            let bound = law.bind(py);
            if bound.hasattr("setup")? {
                bound.call_method1("setup", (info(py, input)?,))?;
            }
            // Its declared signals: a `signals` attribute of names, read once after setup.
            let signals: Vec<String> = match bound.getattr_opt("signals")? {
                Some(names) if !names.is_none() => names.extract().map_err(|_| {
                    pyo3::exceptions::PyTypeError::new_err(
                        "`signals` must be a list of names (str), one per value step returns third",
                    )
                })?,
                _ => vec![],
            };
            Ok((law, signals))
        })
        .map_err(|e: PyErr| {
            Python::attach(|py| format!("robot {robot}'s Python law: {}", traceback(py, &e)))
        })
        .map(|(law, signals)| {
            Box::new(PythonLaw {
                law,
                belief: input.belief.clone(),
                signals: signals.into_iter().map(|n| (n, 0.0)).collect(),
            }) as Box<dyn Agent>
        })
    })?;
    Ok(Registered { name })
}

/// A robot's own model, for its law: the kinematics and gravity of its URDF where it stands
/// (what the robot knows of itself; nothing of the others or of the truth's errors).
#[pyclass(frozen, module = "comanip")]
pub struct RobotModel {
    belief: Belief,
}

#[pymethods]
impl RobotModel {
    /// ĝ(q): the joint torques that hold the robot's own links against gravity [N·m, N], (n,).
    fn gravity<'py>(
        &self,
        py: Python<'py>,
        q: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Py<PyArray1<f64>>> {
        let q = self.joints(&q)?;
        let g = comanip::model::dynamics::gravity(&self.belief.model, &self.belief.x_wr, &q);
        Ok(array(py, g.as_slice()))
    }

    /// Σ_h through the robot's own chain at (q, q̇): a dict with `position` (3,) [m],
    /// `orientation` (x, y, z, w), `twist` [v; ω] (6,), world, and the geometric `jacobian`
    /// (6, n), world, [linear; angular].
    fn frame<'py>(
        &self,
        py: Python<'py>,
        q: PyReadonlyArray1<'py, f64>,
        qd: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let (q, qd) = (self.joints(&q)?, self.joints(&qd)?);
        let f = self.belief.operational_frame(&q, &qd);
        let d = PyDict::new(py);
        d.set_item("position", array(py, f.pose.translation.vector.as_slice()))?;
        d.set_item("orientation", array(py, f.pose.rotation.coords.as_slice()))?;
        d.set_item("twist", array(py, f.twist.as_slice()))?;
        let rows: Vec<Vec<f64>> = f
            .jacobian
            .row_iter()
            .map(|r| r.iter().copied().collect())
            .collect();
        d.set_item(
            "jacobian",
            PyArray2::from_vec2(py, &rows).expect("six rows of n"),
        )?;
        Ok(d)
    }
}

impl RobotModel {
    fn joints(&self, v: &PyReadonlyArray1<'_, f64>) -> PyResult<Vec<f64>> {
        let v = v.as_array().to_vec();
        let n = self.belief.model.ndof();
        if v.len() != n {
            return Err(pyo3::exceptions::PyValueError::new_err(format!(
                "expected {n} joint values (one per joint of robot {}'s URDF), found {}",
                self.belief.id.0 + 1,
                v.len()
            )));
        }
        Ok(v)
    }
}
