//! The tick and the run loop.
//!
//! Every tick (1 ms by default), in this order, each phase timed:
//!
//! 1. **sense**   – each robot reads its own joints and grasp wrench ([`LocalSensors`]);
//! 2. **agents**  – each agent steps on its sensors and inbox, returns torques and a message;
//!    the bus delivers the messages along the graph for a later tick;
//! 3. **actuate** – torques are saturated at the URDF limits and applied to the multibodies;
//! 4. **human**   – the scripted human force is applied at its grasp point;
//! 5. **physics** – one rapier step; grasp-wrench sensors and truth updated; non-finite state
//!    stops the run with an error naming the tick and the quantity;
//! 6. **record**  – the tick's signals go to `metrics.csv` and the `.rrd` buffers.
//!
//! A failed or interrupted run still closes its recording and writes its summary.

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use serde::Serialize;

use crate::control::agent::RobotSetup;
use crate::control::agent::{Agent, Message};
use crate::control::bus::Bus;
use crate::control::graph::Graph;
use crate::control::robot_agent::RobotAgent;
use crate::control::trajectory_observer::chi_error;
use crate::math::{Vec3, Vec6};
use crate::record::rrd::{RecordError, RrdWriter};
use crate::record::signals::TickExtras;
use crate::record::{MetricsCsv, Outputs, Row};
use crate::scene::{Scene, SceneError};
use crate::world::World;

#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error(transparent)]
    Record(#[from] RecordError),
    /// (The source is part of the message, not a chained cause, so it is printed once.)
    #[error("{path}: {error}")]
    Io { path: String, error: std::io::Error },
}

/// How to run.
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    /// Pace the ticks to the wall clock (1 tick per `dt`).
    pub realtime: bool,
    /// Show a progress bar (on a terminal).
    pub progress: bool,
    /// Set from outside (Ctrl-C) to stop at the next tick.
    pub stop: Option<Arc<AtomicBool>>,
    /// Evaluate the analytic (Udwadia–Kalaba) grasp wrenches at every tick and compare
    /// (`comanip compare`).
    pub compare: bool,
}

/// Mean wall time per tick of each phase [µs].
#[derive(Clone, Debug, Default, Serialize)]
pub struct PhaseTimes {
    pub sense_us: f64,
    pub agents_us: f64,
    pub actuate_us: f64,
    pub human_us: f64,
    pub physics_us: f64,
    pub record_us: f64,
    /// The analytic reference of `comanip compare` (0 otherwise).
    pub compare_us: f64,
    pub total_us: f64,
}

/// Tick-time statistics of a `--realtime` run.
#[derive(Clone, Debug, Serialize)]
pub struct RealtimeStats {
    pub missed_deadlines: u64,
    pub tick_time_p50_us: f64,
    pub tick_time_p99_us: f64,
    pub tick_time_max_us: f64,
}

/// `summary.json`. Keys carry their unit (`_m`, `_s`, `_N`, `_Nm`), hence the casing.
#[derive(Clone, Debug, Serialize)]
#[allow(non_snake_case)]
pub struct Summary {
    pub scene: String,
    pub seed: u64,
    pub robots: usize,
    /// `completed`, `interrupted` or `failed`.
    pub status: String,
    pub error: Option<String>,
    pub controller: String,
    pub ticks: u64,
    pub sim_time_s: f64,
    pub wall_time_s: f64,
    pub real_time_factor: f64,
    pub max_grasp_separation_m: f64,
    pub max_grasp_rotation_rad: f64,
    pub max_object_displacement_m: f64,
    pub max_newton_residual_force_N: f64,
    pub max_newton_residual_moment_Nm: f64,
    /// Ticks at which at least one joint torque was saturated, per robot.
    pub saturation_ticks: Vec<u64>,
    /// Ticks at which the robot's joint reference velocity was scaled down to the URDF speed
    /// limits (adaptive law only), per robot.
    pub velocity_limit_ticks: Vec<u64>,
    pub messages_delivered: u64,
    pub messages_lost: u64,
    /// Worst robot, mean of ‖^iĥ_h − h_h‖ over the last simulated second [N].
    pub human_wrench_est_error_final_N: Option<f64>,
    /// First time after which every robot's ‖^iĥ_h − h_h‖ stays within the band (null: never).
    pub human_wrench_est_settle_s: Option<f64>,
    pub human_wrench_est_band_N: f64,
    /// Worst robot, mean of ‖ĥ_int,i − h_int,i‖ over the last second [N, N·m mixed norm].
    pub internal_wrench_est_error_final_N: Option<f64>,
    /// First time the leader's confidence index I_c became 1 [s] (null: never, or no
    /// shared-control layer).
    pub t_confidence_s: Option<f64>,
    /// Largest of ‖k̂_h − k_h‖/‖k_h‖, ‖d̂_h − d_h‖/‖d_h‖, ‖p̂_h,d − p_h,d‖/‖p_h,d‖, averaged over
    /// the last second.
    pub human_params_rel_error_final: Option<f64>,
    /// The relative errors of `human_params_rel_error_final` on the excited axes x and y only:
    /// ‖k̂ − k‖_xy/‖k‖_xy, ‖d̂ − d‖_xy/‖d‖_xy and ‖K̂p̂_h,d − K_h p_h,d‖_xy/‖K_h p_h,d‖ (the last
    /// relative to the full vector: p_h,d is 0 along x and y in the paper's study), the largest
    /// of the three, averaged over the last second.
    pub human_params_rel_error_xy_final: Option<f64>,
    /// ‖h_int − h_int^d‖ over the stacked internal wrenches (h_int^d = 0), mean over the last
    /// second and RMS over the run [N, N·m mixed].
    pub internal_wrench_error_final_N: Option<f64>,
    pub internal_wrench_error_rms_N: Option<f64>,
    /// Median of the same after the first second.
    pub internal_wrench_error_p50_N: Option<f64>,
    /// Mean |z_o − z_v| of Σ_h over the last second: a steady sag [m].
    pub tracking_error_z_final_m: Option<f64>,
    /// Worst robot's 90th percentile of ‖^iĥ_h − h_h‖ after the first second, and its maximum
    /// after `gains.observer_settle_s` [N].
    pub human_wrench_est_error_p90_N: Option<f64>,
    pub human_wrench_est_error_max_N: Option<f64>,
    /// ‖p_v − p_o‖ and ‖ṗ_v − ṗ_o‖ of Σ_h (the leader's x_v against the object), mean over the
    /// last second and RMS over the run.
    pub tracking_error_pos_final_m: Option<f64>,
    pub tracking_error_vel_final_mps: Option<f64>,
    pub tracking_error_pos_rms_m: Option<f64>,
    pub tracking_error_vel_rms_mps: Option<f64>,
    /// Largest ‖τ_i‖ applied (after saturation) over robots and ticks [N·m, N mixed].
    pub control_norm_max: f64,
    /// The robots' stacked input ‖u‖ = ‖[τ_1; …; τ_N]‖ (applied, joint space), mean over the
    /// run: the effort of the paper's Figs. 13 and 16 [N·m, N mixed].
    pub control_norm_mean: f64,
    /// The shared motion (the paper's Figs. 11–16), means over the whole run: ‖f_h‖ [N],
    /// ‖p_h − p_h,d‖ of the object's human grasp point [m], ‖ṗ_h‖ [m/s], and the virtual
    /// object's input ‖u_v‖ of eq. (8) [N, N·m mixed] (mean and max; not the robots' u_i).
    /// Null without a human or without the shared-control layer (u_v).
    pub human_force_mean_N: Option<f64>,
    pub human_target_distance_mean_m: Option<f64>,
    pub object_speed_mean_mps: Option<f64>,
    /// ‖p̈_v‖ of the leader's χ_v, mean over the run [m/s²].
    pub virtual_acceleration_mean_mps2: Option<f64>,
    pub virtual_input_norm_mean: Option<f64>,
    pub virtual_input_norm_max: Option<f64>,
    /// The adaptive law's parameter update is on (`team.low_level = "adaptive"` only).
    pub adaptation: Option<bool>,
    /// Worst follower, mean of ‖^iχ̂_v − χ_v‖ over the last second (all 18 entries; the
    /// acceleration entries chatter by about μ₂·dt).
    pub trajectory_est_error_final: Option<f64>,
    /// Same for the pose entries only, ‖^ix̂_v − x_v‖ [m, rad].
    pub trajectory_est_pose_error_final: Option<f64>,
    pub message_delay_ticks: usize,
    pub message_loss_probability: f64,
    pub phase_us_per_tick: PhaseTimes,
    pub realtime: Option<RealtimeStats>,
    /// rapier vs analytic grasp wrenches (`comanip compare` only).
    #[serde(flatten)]
    pub compare: Option<crate::analytic::compare::CompareSummary>,
}

/// Builds the agents of a scene. Each robot's object model carries the scene's seeded error
/// (uniform ±`team.object_model_error` on the mass and each principal inertia).
pub fn build_agents(scene: &Scene, setups: Vec<RobotSetup>) -> Vec<Box<dyn Agent>> {
    use rand::{Rng, SeedableRng};
    let e = scene.team.object_model_error;
    setups
        .into_iter()
        .map(|mut s| {
            let mut rng =
                rand_chacha::ChaCha8Rng::seed_from_u64(scene.seed ^ (0x000B_1EC7 + s.id.0 as u64));
            let mut factor = || {
                if e > 0.0 {
                    1.0 + rng.random_range(-e..e)
                } else {
                    1.0
                }
            };
            s.object.mass_kg *= factor();
            for k in 0..3 {
                s.object.inertia[(k, k)] *= factor();
            }
            Box::new(RobotAgent::new(scene, s)) as Box<dyn Agent>
        })
        .collect()
}

/// Errors of the agents' estimates against the truth of the step their sensors saw.
#[derive(Clone, Debug, Default)]
struct EstimateErrors {
    /// ‖^iĥ_h − h_h‖, ‖ĥ_int,i − h_int,i‖, ‖^iχ̂_v − χ_v‖ per robot.
    human: Vec<f64>,
    internal: Vec<f64>,
    chi: Vec<f64>,
    /// ‖^ix̂_v − x_v‖ (position and rotation-vector entries), ‖^iẋ̂_v − ẋ_v‖, ‖^iẍ̂_v − ẍ_v‖.
    chi_parts: Vec<[f64; 3]>,
    /// The adaptive law's terms per robot.
    law: Vec<Option<crate::control::agent::LawTerms>>,
    /// ^iĥ_h per robot and the true h_int,i.
    human_est: Vec<Vec6>,
    internal_true: Vec<Vec6>,
    /// Whether each robot's low level was at its joint speed limits.
    velocity_limited: Vec<bool>,
    /// The leader's telemetry (read once per tick, reused by the run loop).
    leader: crate::control::agent::Telemetry,
}

fn estimate_errors(world: &World, agents: &[Box<dyn Agent>], leader: usize) -> EstimateErrors {
    let t = &world.truth;
    let n = agents.len();
    let mean: Vec6 = t.grasp_wrenches.iter().sum::<Vec6>() / n as f64;
    let mut tel: Vec<_> = agents.iter().map(|a| a.telemetry()).collect();
    let chi_v = tel[leader].chi_v;
    let mut e = EstimateErrors::default();
    for (i, ti) in tel.iter().enumerate() {
        let h_int = t.grasp_wrenches[i] - mean;
        let hh = ti.human_wrench.unwrap_or_default();
        e.human.push((hh - t.human_wrench).norm());
        e.internal
            .push(ti.internal_wrench.map_or(0.0, |w| (w - h_int).norm()));
        let (full, parts) = match (ti.chi_v, chi_v) {
            (Some(a), Some(b)) => (
                chi_error(&a, &b),
                std::array::from_fn(|d| (a[d] - b[d]).norm()),
            ),
            _ => (0.0, [0.0; 3]),
        };
        e.chi.push(full);
        e.chi_parts.push(parts);
        e.law.push(ti.law);
        e.human_est.push(hh);
        e.internal_true.push(h_int);
        e.velocity_limited.push(ti.velocity_limited);
    }
    e.leader = tel.swap_remove(leader);
    e
}

/// max(‖k̂ − k‖/‖k‖, ‖d̂ − d‖/‖d‖, ‖p̂_h,d − p_h,d‖/‖p_h,d‖) for π = [d; k; K p_h,d].
pub fn human_params_rel_error(pi_hat: &[f64; 9], truth: &[f64; 9]) -> f64 {
    use crate::control::human_rls::{Pi, split};
    let (kh, dh, ph) = split(&Pi::from_column_slice(pi_hat));
    let (k, d, p) = split(&Pi::from_column_slice(truth));
    let rel = |a: Vec3, b: Vec3| (a - b).norm() / b.norm().max(1e-12);
    rel(kh, k).max(rel(dh, d)).max(rel(ph, p))
}

/// The largest of the relative errors of k̂_h, d̂_h (x and y against x and y) and K̂_hp̂_h,d (x and
/// y against the whole vector) for π = [d; k; K p_h,d]: see `human_params_rel_error_xy_final`.
pub fn human_params_rel_error_xy(pi_hat: &[f64; 9], truth: &[f64; 9]) -> f64 {
    let xy = |a: &[f64; 9], g: usize| Vec3::new(a[3 * g], a[3 * g + 1], 0.0);
    let full = |a: &[f64; 9], g: usize| Vec3::new(a[3 * g], a[3 * g + 1], a[3 * g + 2]);
    let rel = |g: usize, scale: f64| (xy(pi_hat, g) - xy(truth, g)).norm() / scale.max(1e-12);
    let (d, k, kp) = (0, 1, 2);
    rel(d, xy(truth, d).norm())
        .max(rel(k, xy(truth, k).norm()))
        .max(rel(kp, full(truth, kp).norm()))
}

/// Per-tick samples of a figure after a start time, for its percentiles.
#[derive(Default)]
struct Samples(Vec<f64>);

impl Samples {
    /// The `q`-quantile (nearest rank), `None` without samples.
    fn quantile(&self, q: f64) -> Option<f64> {
        let mut v = self.0.clone();
        v.sort_by(f64::total_cmp);
        v.get(((v.len() as f64 - 1.0) * q).round() as usize)
            .copied()
    }
}

/// Accumulates the tracking and internal-wrench figures: [position, velocity, ‖h_int‖].
#[derive(Default)]
struct TrackingStats {
    sum_sq: [f64; 3],
    ticks: u64,
    last_sum: [f64; 3],
    last_ticks: u64,
    control_norm_max: f64,
    /// Σ over ticks of the stacked ‖τ‖.
    control_norm_sum: f64,
}

impl TrackingStats {
    fn add(&mut self, e_p: f64, e_v: f64, h_int: f64, last_second: bool) {
        for (k, v) in [e_p, e_v, h_int].into_iter().enumerate() {
            self.sum_sq[k] += v * v;
            if last_second {
                self.last_sum[k] += v;
            }
        }
        self.ticks += 1;
        if last_second {
            self.last_ticks += 1;
        }
    }
    fn final_mean(&self, k: usize) -> Option<f64> {
        (self.last_ticks > 0).then(|| self.last_sum[k] / self.last_ticks as f64)
    }
    fn rms(&self, k: usize) -> Option<f64> {
        (self.ticks > 0).then(|| (self.sum_sq[k] / self.ticks as f64).sqrt())
    }
}

/// What the agents run, in words (for the summary).
fn controller_description(scene: &Scene) -> String {
    let leader = if scene.team.leader_layer == "shared_control" {
        "leader: human RLS (13)-(17) + admittance (18) / LQT (20)-(25) on the virtual object (8)"
    } else {
        "leader: publishes x_v = x_r,d"
    };
    let low = match scene.team.low_level.as_str() {
        "adaptive" => {
            if scene.gains.adaptation {
                "adaptive (41)-(47), parameter update on"
            } else {
                "adaptive (41)-(47), parameter update off"
            }
        }
        "track" => "joint-space tracking of x_v (differential IK + computed torque)",
        _ => "hold (joint PD + gravity compensation + 1/N of the object's weight)",
    };
    format!("wrench observer (28)-(38); {leader}; followers: observer (39); low level: {low}")
}

/// Accumulates the shared-motion means of the summary (Figs. 11–16).
#[derive(Default)]
struct MotionStats {
    /// Σ‖f_h‖, Σ‖p_h − p_h,d‖, Σ‖ṗ_h‖ over `ticks`; Σ‖u_v‖ and its max over `u_ticks`.
    sums: [f64; 3],
    ticks: u64,
    u_sum: f64,
    u_max: f64,
    u_ticks: u64,
    /// Σ‖p̈_v‖ of the leader's χ_v over `a_ticks`.
    a_sum: f64,
    a_ticks: u64,
}

impl MotionStats {
    fn mean(&self, k: usize) -> Option<f64> {
        (self.ticks > 0).then(|| self.sums[k] / self.ticks as f64)
    }
}

/// Accumulates the summary's estimation figures.
#[derive(Default)]
struct EstimateStats {
    last_second_sums: Vec<[f64; 4]>,
    last_second_ticks: u64,
    /// Last tick at which some robot's human-wrench error was outside the band.
    last_violation: Option<u64>,
}

impl EstimateStats {
    fn add(&mut self, tick: u64, e: &EstimateErrors, in_last_second: bool, band: f64) {
        if e.human.iter().any(|&x| x > band) {
            self.last_violation = Some(tick);
        }
        if in_last_second {
            if self.last_second_sums.is_empty() {
                self.last_second_sums = vec![[0.0; 4]; e.human.len()];
            }
            for (i, s) in self.last_second_sums.iter_mut().enumerate() {
                s[0] += e.human[i];
                s[1] += e.internal[i];
                s[2] += e.chi[i];
                s[3] += e.chi_parts[i][0];
            }
            self.last_second_ticks += 1;
        }
    }

    /// Worst robot's mean over the last second of quantity `k`.
    fn final_worst(&self, k: usize) -> Option<f64> {
        (self.last_second_ticks > 0).then(|| {
            self.last_second_sums
                .iter()
                .map(|s| s[k] / self.last_second_ticks as f64)
                .fold(0.0, f64::max)
        })
    }
}

/// A grasp that opens wider than this [m] means the simulation diverged: the fixed joints hold
/// to about 1e-6 m in every healthy run (2e-6 m on the paper's study), so 1 cm is 10⁴ times that.
pub const DIVERGED_SEPARATION_M: f64 = 0.01;

/// A joint faster than this many times its URDF speed limit means the simulation diverged
/// (the adaptive law keeps its references within the limits; a healthy run stays below 1.1×).
pub const DIVERGED_SPEED_FACTOR: f64 = 10.0;

/// An object faster than this [m/s, and rad/s] means the simulation diverged (the paper's
/// study moves it at up to 2.5 m/s).
pub const DIVERGED_OBJECT_SPEED_MPS: f64 = 50.0;

/// Whether the state after a step shows a diverged simulation: a grasp opened past
/// [`DIVERGED_SEPARATION_M`], the object faster than [`DIVERGED_OBJECT_SPEED_MPS`], or a joint
/// faster than [`DIVERGED_SPEED_FACTOR`] times its limit
/// (a team that flies off together keeps its grasps closed). The message names the tick, the
/// robot and the quantity.
fn diverged(world: &World) -> Option<String> {
    let at = format!(
        "diverged at tick {} (t = {:.3} s)",
        world.tick,
        world.time_s()
    );
    for (i, (d, _)) in world.truth.separations.iter().enumerate() {
        if *d > DIVERGED_SEPARATION_M {
            return Some(format!(
                "{at}: the grasp of robot {} separated by {d:.3e} m (a rigid grasp holds to \
                 ~1e-6 m; the limit is {DIVERGED_SEPARATION_M} m)",
                i + 1
            ));
        }
    }
    let (v, w) = world.object_velocity();
    if v.norm() > DIVERGED_OBJECT_SPEED_MPS || w.norm() > DIVERGED_OBJECT_SPEED_MPS {
        return Some(format!(
            "{at}: the object moves at {:.3e} m/s and {:.3e} rad/s (the limit is \
             {DIVERGED_OBJECT_SPEED_MPS})",
            v.norm(),
            w.norm()
        ));
    }
    for i in 0..world.robots.len() {
        let (_, qd) = world.joint_state(i);
        for (v, j) in qd.iter().zip(&world.model.joints) {
            if v.abs() > DIVERGED_SPEED_FACTOR * j.velocity {
                return Some(format!(
                    "{at}: joint {} of robot {} moves at {v:.3e} (its URDF limit is {}, the \
                     limit here {DIVERGED_SPEED_FACTOR}× that)",
                    j.name,
                    i + 1,
                    j.velocity
                ));
            }
        }
    }
    None
}

/// The first non-finite joint torque of this tick's controller outputs, as a failure message.
fn non_finite_torque(world: &World, torques: &[nalgebra::DVector<f64>]) -> Option<String> {
    torques.iter().enumerate().find_map(|(i, tau)| {
        let k = tau.iter().position(|t| !t.is_finite())?;
        Some(format!(
            "non-finite torque of joint {} of robot {} (its controller's output) at tick {} \
             (t = {:.3} s)",
            world.model.joints[k].name,
            i + 1,
            world.tick,
            world.time_s()
        ))
    })
}

/// Runs a scene, writing its outputs into `outputs.dir` (which must exist). Returns the
/// summary; a numerical failure is reported in it (status `failed`) after the recording is
/// closed, and also returned as an error by [`run_to_end`].
pub fn run(scene: &Scene, outputs: &Outputs, opts: &RunOptions) -> Result<Summary, RunError> {
    let (mut world, setups) = World::build(scene)?;
    let graph = Graph::from_spec(&scene.graph, scene.team.n, scene.team.leader - 1)
        .map_err(|(k, m)| SceneError::new(&scene.source, k, m))?;
    let mut bus = Bus::new(
        graph,
        scene.graph.delay_ticks,
        scene.graph.loss_probability,
        scene.seed,
    );
    let mut agents = build_agents(scene, setups);
    let n = world.robots.len();
    let ticks = scene.ticks();
    let initial = world.object_pose().translation.vector;

    let mut extras = TickExtras {
        torque_norms: vec![0.0; n],
        ..TickExtras::default()
    };
    extras.set_estimates(n);
    if scene.team.low_level == "adaptive" {
        extras.law = vec![Some(Default::default()); n];
    }
    let leader = scene.team.leader - 1;
    let mut est_stats = EstimateStats::default();
    let (mut params_err_sum, mut params_ticks) = (0.0, 0u64);
    let mut track = TrackingStats::default();
    // After the first second: ‖h_int‖ and each robot's ‖^iĥ_h − h_h‖ (for the percentiles);
    // the worst ‖^iĥ_h − h_h‖ after the observer's settling time; Σ|z_o − z_v| over the last
    // second; the xy human-parameter error over the last second.
    let after_first_second = (1.0 / scene.physics.dt_s).round() as u64;
    let settle_tick = (scene.gains.observer_settle_s / scene.physics.dt_s).round() as u64;
    let mut h_int_samples = Samples::default();
    let mut human_err_samples: Vec<Samples> = (0..n).map(|_| Samples::default()).collect();
    let mut human_err_max: Option<f64> = None;
    let (mut z_err_sum, mut z_err_ticks) = (0.0, 0u64);
    let mut params_xy_err_sum = 0.0;
    let mut motion = MotionStats::default();
    // The leader's layer is named from the first tick on, so its signals exist from the start.
    if let Some(l) = agents[leader]
        .telemetry()
        .leader
        .or_else(|| (scene.team.leader_layer == "shared_control").then(Default::default))
    {
        extras.leader = Some((l, world.human.parameters(0.0), Vec6::zeros()));
    }
    let last_second_from = ticks.saturating_sub((1.0 / scene.physics.dt_s).round() as u64);
    let mut comparison = opts
        .compare
        .then(|| crate::analytic::compare::Comparison::new(&world));
    if comparison.is_some() {
        extras.compare = Some(Default::default());
        extras.compare.as_mut().unwrap().force_error = vec![0.0; n];
        extras.compare.as_mut().unwrap().moment_error = vec![0.0; n];
    }
    let names = Row::signal_names(&world, &extras, &initial);
    let io = |p: &Path| {
        let path = p.display().to_string();
        move |error| RunError::Io { path, error }
    };
    let metrics_path = outputs
        .metrics
        .clone()
        .unwrap_or_else(|| std::path::PathBuf::from("metrics.csv"));
    let mut csv = match &outputs.metrics {
        Some(p) => Some(MetricsCsv::create(p, &names).map_err(io(p))?),
        None => None,
    };
    let mut rrd = match &outputs.rrd {
        Some(p) => Some(RrdWriter::create(
            p,
            &world,
            names.clone(),
            leader,
            scene.duration_s,
        )?),
        None => None,
    };
    let every_3d = ((1.0 / (scene.record.rate_3d_hz * scene.physics.dt_s)).round() as u64).max(1);
    let flush_every = ((1.0 / scene.physics.dt_s).round() as u64).max(1);

    let bar = if opts.progress {
        let b = indicatif::ProgressBar::new(ticks);
        b.set_style(
            indicatif::ProgressStyle::with_template("{bar:40} {percent:>3}% sim {msg} eta {eta}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b
    } else {
        indicatif::ProgressBar::hidden()
    };

    let mut row = Row::new();
    // sense, agents, actuate, human, physics, record, comparison
    let mut times = [Duration::ZERO; 7];
    let mut tick_times_us: Vec<f64> = vec![];
    let mut missed = 0u64;
    let mut max_sep: f64 = 0.0;
    let mut max_rot: f64 = 0.0;
    let mut max_disp: f64 = 0.0;
    let mut max_res_f: f64 = 0.0;
    let mut max_res_m: f64 = 0.0;
    let mut saturation_ticks = vec![0u64; n];
    let mut velocity_limit_ticks = vec![0u64; n];
    let mut status = "completed";
    let mut failure: Option<String> = None;
    let mut outgoing: Vec<Message> = Vec::with_capacity(n);
    let wall0 = Instant::now();
    let mut done = 0u64;
    if let Some(r) = rrd.as_mut() {
        row.fill(&world, &extras, &initial);
        r.push_frame(0, &world);
    }
    for tick in 0..ticks {
        if opts
            .stop
            .as_ref()
            .is_some_and(|s| s.load(Ordering::Relaxed))
        {
            status = "interrupted";
            break;
        }
        let t_start = Instant::now();
        // 1. sense
        let sensors: Vec<_> = (0..n).map(|i| world.sense(i)).collect();
        let t1 = Instant::now();
        // 2. agents
        outgoing.clear();
        let mut torques = Vec::with_capacity(n);
        for (i, agent) in agents.iter_mut().enumerate() {
            let out = agent.step(&sensors[i], bus.inbox(i));
            torques.push(out.torques);
            outgoing.push(out.message);
        }
        bus.exchange(&outgoing);
        // The sensors saw the previous step: compare with that step's truth (plots only).
        let mut errors = estimate_errors(&world, &agents, leader);
        est_stats.add(
            tick,
            &errors,
            tick >= last_second_from,
            scene.record.estimate_band_N,
        );
        if tick >= after_first_second {
            for (samples, e) in human_err_samples.iter_mut().zip(&errors.human) {
                samples.0.push(*e);
            }
        }
        if tick >= settle_tick && scene.human.enabled {
            let worst = errors.human.iter().copied().fold(0.0, f64::max);
            human_err_max = Some(human_err_max.map_or(worst, |m: f64| m.max(worst)));
        }
        extras.human_est_error = errors.human;
        extras.internal_est_error = errors.internal;
        extras.chi_est_error = errors.chi;
        extras.human_est = errors.human_est;
        extras.internal_true = errors.internal_true;
        extras.chi_est_parts = std::mem::take(&mut errors.chi_parts);
        extras.law = std::mem::take(&mut errors.law);
        for (count, limited) in velocity_limit_ticks
            .iter_mut()
            .zip(&errors.velocity_limited)
        {
            *count += u64::from(*limited);
        }
        let lt = std::mem::take(&mut errors.leader);
        if let (Some(l), Some(chi)) = (lt.leader, lt.chi_v) {
            let truth = world.human.parameters(world.time_s());
            if tick >= last_second_from {
                params_err_sum += human_params_rel_error(&l.pi_hat, &truth);
                params_xy_err_sum += human_params_rel_error_xy(&l.pi_hat, &truth);
                params_ticks += 1;
            }
            let u = l.u_v.norm();
            motion.u_sum += u;
            motion.u_max = motion.u_max.max(u);
            motion.u_ticks += 1;
            extras.leader = Some((l, truth, chi[0]));
        }
        // Σ_h of the object (x_o), at the state the agents saw this tick.
        let (p_h, v_h) = world.human_point();
        if scene.human.enabled {
            let p_hd = Vec3::from(scene.human.desired_position_m);
            let f_h = world.truth.human_wrench.fixed_rows::<3>(0).norm();
            for (k, v) in [f_h, (p_h - p_hd).norm(), v_h.norm()]
                .into_iter()
                .enumerate()
            {
                motion.sums[k] += v;
            }
            motion.ticks += 1;
        }
        if let Some(chi) = lt.chi_v {
            motion.a_sum += chi[2].fixed_rows::<3>(0).norm();
            motion.a_ticks += 1;
            let e_p = (chi[0].fixed_rows::<3>(0) - p_h).norm();
            let e_v = (chi[1].fixed_rows::<3>(0) - v_h).norm();
            let h_int: f64 = extras
                .internal_true
                .iter()
                .map(|h| h.norm_squared())
                .sum::<f64>()
                .sqrt();
            track.add(e_p, e_v, h_int, tick >= last_second_from);
            if tick >= after_first_second {
                h_int_samples.0.push(h_int);
            }
            if tick >= last_second_from {
                z_err_sum += (chi[0][2] - p_h[2]).abs();
                z_err_ticks += 1;
            }
        }
        let t2 = Instant::now();
        // A controller that returns a non-finite torque stops the run here, naming it: the
        // world would saturate nothing (NaN compares false) and integrate garbage.
        if let Some(e) = non_finite_torque(&world, &torques) {
            status = "failed";
            failure = Some(e);
            break;
        }
        // 3. actuate
        world.clear_forces();
        for (i, tau) in torques.iter_mut().enumerate() {
            if world.actuate(i, tau) > 0 {
                saturation_ticks[i] += 1;
            }
            extras.torque_norms[i] = tau.norm();
            track.control_norm_max = track.control_norm_max.max(extras.torque_norms[i]);
        }
        track.control_norm_sum += extras
            .torque_norms
            .iter()
            .map(|t| t * t)
            .sum::<f64>()
            .sqrt();
        let t3 = Instant::now();
        // 4. human
        world.apply_human();
        let t4 = Instant::now();
        // (comparison only) the analytic wrenches at this state; timed apart from physics
        if let Some(c) = comparison.as_mut() {
            c.before_step(&world, &torques);
        }
        let t4b = Instant::now();
        // 5. physics
        let stepped = world.step();
        let t5 = Instant::now();
        if let Some(c) = comparison.as_mut() {
            extras.compare = Some(c.after_step(&world));
        }
        let t5b = Instant::now();
        times[6] += (t4b - t4) + (t5b - t5);
        // 6. record (also the failing tick, so the recording shows what went wrong)
        row.fill(&world, &extras, &initial);
        // Every recorded signal must be finite: a non-finite estimate or figure stops the run
        // here, named, and is not written (metrics.csv never holds NaN or inf).
        if let Some(k) = row.values.iter().position(|v| !v.is_finite()) {
            status = "failed";
            // The world's own check names the joint or grasp when the state itself went bad.
            failure = Some(match &stepped {
                Err(e) => e.to_string(),
                Ok(()) => format!(
                    "non-finite {} at tick {} (t = {:.3} s)",
                    names.get(k).map_or("signal", String::as_str),
                    world.tick,
                    world.time_s()
                ),
            });
            break;
        }
        // A write error (a full disk) ends the run as failed; the summary is still written
        // if the disk allows it.
        if let Some(c) = csv.as_mut()
            && let Err(e) = c.row(world.time_s(), &row.values)
        {
            status = "failed";
            failure = Some(format!("writing {}: {e}", metrics_path.display()));
            csv = None;
            break;
        }
        if let Some(r) = rrd.as_mut() {
            r.push_scalars(world.tick, &row.values);
            if world.tick % every_3d == 0 {
                r.push_frame(world.tick, &world);
            }
            if world.tick % flush_every == 0
                && let Err(e) = r.flush()
            {
                status = "failed";
                failure = Some(e.to_string());
                break;
            }
        }
        for (d, a) in &world.truth.separations {
            max_sep = max_sep.max(*d);
            max_rot = max_rot.max(*a);
        }
        max_disp = max_disp.max((world.object_pose().translation.vector - initial).norm());
        let res = world.truth.newton_residual;
        max_res_f = max_res_f.max(res.fixed_rows::<3>(0).norm());
        max_res_m = max_res_m.max(res.fixed_rows::<3>(3).norm());
        let t6 = Instant::now();
        for (k, (a, b)) in [
            (t_start, t1),
            (t1, t2),
            (t2, t3),
            (t3, t4),
            (t4b, t5),
            (t5b, t6),
        ]
        .iter()
        .enumerate()
        {
            times[k] += *b - *a;
        }
        done = tick + 1;
        if opts.realtime {
            let dt = Duration::from_secs_f64(scene.physics.dt_s);
            let used = t6 - t_start;
            tick_times_us.push(used.as_secs_f64() * 1e6);
            let deadline = wall0 + dt * (done as u32);
            let now = Instant::now();
            if now > deadline {
                missed += 1;
            } else {
                std::thread::sleep(deadline - now);
            }
        }
        if done.is_multiple_of(100) {
            bar.set_position(done);
            bar.set_message(format!("{:.1} s", world.time_s()));
        }
        if let Err(e) = stepped {
            status = "failed";
            failure = Some(e.to_string());
            break;
        }
        if let Some(e) = diverged(&world) {
            status = "failed";
            failure = Some(e);
            break;
        }
    }
    bar.finish_and_clear();
    let wall = wall0.elapsed().as_secs_f64();
    // Closing the files: a failure here is the run's error unless it already had one.
    if let Some(c) = csv
        && let Err(e) = c.finish()
        && failure.is_none()
    {
        status = "failed";
        failure = Some(format!("writing {}: {e}", metrics_path.display()));
    }
    if let Some(r) = rrd
        && let Err(e) = r.finish()
        && failure.is_none()
    {
        status = "failed";
        failure = Some(e.to_string());
    }
    let per_tick = |d: Duration| {
        if done > 0 {
            d.as_secs_f64() * 1e6 / done as f64
        } else {
            0.0
        }
    };
    let phase = PhaseTimes {
        sense_us: per_tick(times[0]),
        agents_us: per_tick(times[1]),
        actuate_us: per_tick(times[2]),
        human_us: per_tick(times[3]),
        physics_us: per_tick(times[4]),
        record_us: per_tick(times[5]),
        compare_us: per_tick(times[6]),
        total_us: per_tick(times.iter().sum()),
    };
    let realtime = opts.realtime.then(|| {
        let mut v = tick_times_us.clone();
        v.sort_by(f64::total_cmp);
        let pct = |p: f64| {
            v.get(((v.len() as f64 - 1.0) * p).round() as usize)
                .copied()
                .unwrap_or(0.0)
        };
        RealtimeStats {
            missed_deadlines: missed,
            tick_time_p50_us: pct(0.5),
            tick_time_p99_us: pct(0.99),
            tick_time_max_us: v.last().copied().unwrap_or(0.0),
        }
    });
    let sim_time = done as f64 * scene.physics.dt_s;
    let summary = Summary {
        scene: scene.name.clone(),
        seed: scene.seed,
        robots: n,
        status: status.into(),
        error: failure,
        controller: controller_description(scene),
        ticks: done,
        sim_time_s: sim_time,
        wall_time_s: wall,
        real_time_factor: if wall > 0.0 { sim_time / wall } else { 0.0 },
        max_grasp_separation_m: max_sep,
        max_grasp_rotation_rad: max_rot,
        max_object_displacement_m: max_disp,
        max_newton_residual_force_N: max_res_f,
        max_newton_residual_moment_Nm: max_res_m,
        saturation_ticks,
        velocity_limit_ticks,
        messages_delivered: bus.delivered,
        messages_lost: bus.lost,
        human_wrench_est_error_final_N: est_stats.final_worst(0),
        human_wrench_est_settle_s: match est_stats.last_violation {
            None => Some(0.0),
            Some(k) if k + 1 < done => Some((k + 1) as f64 * scene.physics.dt_s),
            Some(_) => None,
        },
        human_wrench_est_band_N: scene.record.estimate_band_N,
        internal_wrench_est_error_final_N: est_stats.final_worst(1),
        trajectory_est_error_final: est_stats.final_worst(2),
        trajectory_est_pose_error_final: est_stats.final_worst(3),
        message_delay_ticks: scene.graph.delay_ticks,
        message_loss_probability: scene.graph.loss_probability,
        phase_us_per_tick: phase,
        realtime,
        compare: comparison.as_ref().and_then(|c| c.summary()),
        t_confidence_s: agents[leader].telemetry().t_confidence,
        internal_wrench_error_final_N: track.final_mean(2),
        internal_wrench_error_rms_N: track.rms(2),
        internal_wrench_error_p50_N: h_int_samples.quantile(0.5),
        tracking_error_z_final_m: (z_err_ticks > 0).then(|| z_err_sum / z_err_ticks as f64),
        human_wrench_est_error_p90_N: human_err_samples
            .iter()
            .filter_map(|s| s.quantile(0.9))
            .reduce(f64::max),
        human_wrench_est_error_max_N: human_err_max,
        tracking_error_pos_final_m: track.final_mean(0),
        tracking_error_vel_final_mps: track.final_mean(1),
        tracking_error_pos_rms_m: track.rms(0),
        tracking_error_vel_rms_mps: track.rms(1),
        control_norm_max: track.control_norm_max,
        control_norm_mean: track.control_norm_sum / done.max(1) as f64,
        human_force_mean_N: motion.mean(0),
        human_target_distance_mean_m: motion.mean(1),
        object_speed_mean_mps: motion.mean(2),
        virtual_acceleration_mean_mps2: (motion.a_ticks > 0)
            .then(|| motion.a_sum / motion.a_ticks as f64),
        virtual_input_norm_mean: (motion.u_ticks > 0).then(|| motion.u_sum / motion.u_ticks as f64),
        virtual_input_norm_max: (motion.u_ticks > 0).then_some(motion.u_max),
        adaptation: (scene.team.low_level == "adaptive").then_some(scene.gains.adaptation),
        human_params_rel_error_final: (params_ticks > 0)
            .then(|| params_err_sum / params_ticks as f64),
        human_params_rel_error_xy_final: (params_ticks > 0)
            .then(|| params_xy_err_sum / params_ticks as f64),
    };
    let json = serde_json::to_string_pretty(&summary).unwrap_or_default();
    std::fs::write(&outputs.summary, json + "\n").map_err(io(&outputs.summary))?;
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The xy human-parameter error against hand-computed values: π = [d; k; K p_h,d] of the
    /// paper's study (p_h,d = (0, 0, 0.94), k = 50, d = 20 on every axis).
    #[test]
    fn xy_human_parameter_error_by_hand() {
        let truth = [20.0, 20.0, 20.0, 50.0, 50.0, 50.0, 0.0, 0.0, 47.0];
        // d off by 3 along x: 3/‖(20, 20)‖; z errors are ignored.
        let mut hat = truth;
        hat[0] += 3.0;
        hat[2] += 100.0;
        hat[8] -= 40.0;
        let e = human_params_rel_error_xy(&hat, &truth);
        assert!((e - 3.0 / 800f64.sqrt()).abs() < 1e-15, "{e}");
        // K p_h,d off by (4, 3) along x, y: 5 over ‖K_h p_h,d‖ = 47.
        let mut hat = truth;
        hat[6] = 4.0;
        hat[7] = 3.0;
        let e = human_params_rel_error_xy(&hat, &truth);
        assert!((e - 5.0 / 47.0).abs() < 1e-15, "{e}");
        assert_eq!(human_params_rel_error_xy(&truth, &truth), 0.0);
    }

    /// Nearest-rank quantiles of 0 … 100.
    #[test]
    fn sample_quantiles() {
        let s = Samples((0..=100).rev().map(f64::from).collect());
        assert_eq!(s.quantile(0.5), Some(50.0));
        assert_eq!(s.quantile(0.9), Some(90.0));
        assert_eq!(Samples::default().quantile(0.5), None);
    }
}
