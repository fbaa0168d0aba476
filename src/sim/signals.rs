//! The quantities of a tick that the recording and the summary read, each computed once,
//! here ([`TickSignals::update`]): the step's [`Truth`] and the agents' estimates against the
//! truth of the state their sensors saw. `record::signals::Row` writes them under the names of
//! `record/names.rs` (metrics.csv and the `.rrd`); `summary::SummaryBuilder` reduces the same
//! values into `summary.json`. Nothing is copied field by field between the two, and nothing
//! here is computed unless a run asks for it (the tick itself does not).

use super::Simulation;
use crate::control::agent::LawTerms;
use crate::control::shared_control::SharedControlTelemetry;
use crate::control::trajectory_observer::chi_error;
use crate::math::{Vec3, Vec6};
use crate::scene::{LeaderLayer, LowLevelLaw, Scene};
use crate::world::Truth;

/// The declared signals' values from a law's report: by position while its names keep their
/// order (no search, no allocation), else by name; NaN for a declared one it left out.
fn declared_values(declared: &mut [(String, f64)], reported: &[(String, f64)]) {
    for (k, (name, v)) in declared.iter_mut().enumerate() {
        *v = match reported.get(k) {
            Some((n, x)) if n == name => *x,
            _ => reported
                .iter()
                .find(|(n, _)| n == name)
                .map_or(f64::NAN, |(_, x)| *x),
        };
    }
}

/// Refuses declared signal names that would not make one clean column each: empty, with a
/// character outside letters, digits, `_`, `-` and `.`, or twice for one robot.
pub fn check_declared(telemetry: &[crate::control::agent::Telemetry]) -> Result<(), String> {
    for (i, t) in telemetry.iter().enumerate() {
        for (k, (name, _)) in t.signals.iter().enumerate() {
            let clean = !name.is_empty()
                && name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || "_-.".contains(c));
            if !clean {
                return Err(format!(
                    "robot {}'s law declares a signal named {name:?}: a name is letters, \
                     digits, `_`, `-` and `.`",
                    i + 1
                ));
            }
            if t.signals[..k].iter().any(|(n, _)| n == name) {
                return Err(format!(
                    "robot {}'s law declares the signal {name:?} twice",
                    i + 1
                ));
            }
        }
    }
    Ok(())
}

/// The leader's shared-control layer as recorded.
#[derive(Clone, Debug, Default)]
pub struct LeaderSignals {
    pub layer: SharedControlTelemetry,
    /// The true π_h = [d; k; K p_h,d] at the time the sensors saw.
    pub pi_true: [f64; 9],
    /// The leader's x_v (pose of Σ_h) [m, rad].
    pub x_v: Vec6,
}

/// Tracking of Σ_h by the leader's χ_v, against the object the sensors saw.
#[derive(Clone, Copy, Debug, Default)]
pub struct Tracking {
    /// ‖p_v − p_h‖ [m], ‖ṗ_v − ṗ_h‖ [m/s], |z_v − z_h| [m], ‖p̈_v‖ [m/s²].
    pub pos_m: f64,
    pub vel_mps: f64,
    pub z_m: f64,
    pub acceleration_mps2: f64,
}

/// One tick's signals (sized once per run; refilled in place).
#[derive(Clone, Debug, Default)]
pub struct TickSignals {
    /// The step's truth: the grasps' separations and the object's Newton–Euler residual.
    pub truth: Truth,
    /// Per robot: ^iĥ_h [N; N·m], ‖^iĥ_h − h_h‖ [N], ‖ĥ_int,i − h_int,i‖ [N, N·m mixed],
    /// ‖^iχ̂_v − χ_v‖ (18 entries, mixed) and its parts ‖^ix̂_v − x_v‖, ‖^iẋ̂_v − ẋ_v‖,
    /// ‖^iẍ̂_v − ẍ_v‖; the true h_int,i [N; N·m].
    pub human_est: Vec<Vec6>,
    pub human_est_error: Vec<f64>,
    pub internal_est_error: Vec<f64>,
    pub chi_est_error: Vec<f64>,
    pub chi_est_parts: Vec<[f64; 3]>,
    pub internal_true: Vec<Vec6>,
    /// ‖[h_int,1; …; h_int,N]‖ of the true internal wrenches [N, N·m mixed].
    pub internal_stacked: f64,
    /// Per robot: the low level was at its joint speed limits.
    pub velocity_limited: Vec<bool>,
    /// Per robot: the adaptive law's terms, the last it reported (`None`: another law). A
    /// robot that has not answered yet (in its own process, in real time) keeps its last.
    pub law: Vec<Option<LawTerms>>,
    /// Per robot: its law's declared signals (`Telemetry::signals` before the first step),
    /// each with its latest value (NaN while the law does not report it).
    pub own: Vec<Vec<(String, f64)>>,
    /// The leader's layer as last reported, and whether it reported this tick.
    pub leader: Option<LeaderSignals>,
    pub leader_fresh: bool,
    /// This tick's tracking, when the leader has a χ_v.
    pub tracking: Option<Tracking>,
    /// The last tick's rapier vs analytic comparison (`comanip compare`).
    pub compare: Option<super::compare::CompareTick>,
}

impl TickSignals {
    /// Sized for the scene's run, with the leader's layer and the comparison present from the
    /// first tick on, so that every signal has its column from the start.
    pub fn for_run(scene: &Scene, sim: &Simulation) -> TickSignals {
        let n = sim.world.robots();
        let leader = sim.host.telemetry()[sim.leader]
            .leader
            .clone()
            .or_else(|| {
                (scene.team.leader_layer == LeaderLayer::SharedControl).then(Default::default)
            })
            .map(|layer| LeaderSignals {
                layer,
                pi_true: sim.world.model().human.parameters(0.0),
                x_v: Vec6::zeros(),
            });
        TickSignals {
            truth: sim.world.truth(),
            human_est: vec![Vec6::zeros(); n],
            human_est_error: vec![0.0; n],
            internal_est_error: vec![0.0; n],
            chi_est_error: vec![0.0; n],
            chi_est_parts: vec![[0.0; 3]; n],
            internal_true: vec![Vec6::zeros(); n],
            internal_stacked: 0.0,
            velocity_limited: vec![false; n],
            law: if scene.team.low_level == LowLevelLaw::Adaptive {
                vec![Some(LawTerms::default()); n]
            } else {
                vec![None; n]
            },
            own: sim
                .host
                .telemetry()
                .iter()
                .map(|t| t.signals.clone())
                .collect(),
            leader,
            leader_fresh: false,
            tracking: None,
            compare: sim.comparison().map(|_| super::compare::CompareTick {
                force_error: vec![0.0; n],
                moment_error: vec![0.0; n],
                grasp_moment_error: vec![0.0; n],
                internal_error: 0.0,
            }),
        }
    }

    /// This tick's signals, after [`Simulation::tick`]: the step's truth, and every agent's
    /// estimates against the truth of the state its sensors saw ([`Simulation::seen`]).
    pub fn update(&mut self, sim: &Simulation, compare: Option<&super::compare::CompareTick>) {
        sim.world.truth_into(&mut self.truth);
        let seen = sim.seen();
        let tel = sim.host.telemetry();
        let n = tel.len();
        let mean: Vec6 = seen.grasp_wrenches.iter().sum::<Vec6>() / n as f64;
        let chi_v = tel[sim.leader].chi_v;
        for (i, ti) in tel.iter().enumerate() {
            let h_int = seen.grasp_wrenches[i] - mean;
            let hh = ti.human_wrench.unwrap_or_default();
            self.human_est[i] = hh;
            self.human_est_error[i] = (hh - seen.human_wrench).norm();
            self.internal_est_error[i] = ti.internal_wrench.map_or(0.0, |w| (w - h_int).norm());
            (self.chi_est_error[i], self.chi_est_parts[i]) = match (ti.chi_v, chi_v) {
                (Some(a), Some(b)) => (
                    chi_error(&a, &b),
                    std::array::from_fn(|d| (a[d] - b[d]).norm()),
                ),
                _ => (0.0, [0.0; 3]),
            };
            self.internal_true[i] = h_int;
            self.velocity_limited[i] = ti.velocity_limited;
            if let (Some(old), Some(new)) = (self.law.get_mut(i), ti.law) {
                *old = Some(new);
            }
            if let Some(own) = self.own.get_mut(i) {
                declared_values(own, &ti.signals);
            }
        }
        self.internal_stacked = self
            .internal_true
            .iter()
            .map(|h| h.norm_squared())
            .sum::<f64>()
            .sqrt();
        let leader = &tel[sim.leader];
        self.leader_fresh = false;
        if let (Some(l), Some(chi)) = (&leader.leader, chi_v) {
            self.leader = Some(LeaderSignals {
                layer: l.clone(),
                pi_true: seen.pi_true,
                x_v: chi[0],
            });
            self.leader_fresh = true;
        }
        self.tracking = chi_v.map(|chi| {
            let top = |v: &Vec6| Vec3::new(v[0], v[1], v[2]);
            Tracking {
                pos_m: (top(&chi[0]) - seen.p_h).norm(),
                vel_mps: (top(&chi[1]) - seen.v_h).norm(),
                z_m: (chi[0][2] - seen.p_h[2]).abs(),
                acceleration_mps2: top(&chi[2]).norm(),
            }
        });
        if let Some(c) = compare {
            self.compare = Some(c.clone());
        }
    }
}
