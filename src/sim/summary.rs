//! `summary.json`: its keys ([`Summary`]) and the accumulators that build it from the ticks
//! ([`SummaryBuilder`]).

use std::time::Duration;

use serde::{Deserialize, Serialize};

use super::signals::TickSignals;
use super::{Phase, Seen, Simulation, TickReport};

/// The recording's slot in `phase_totals`, after the tick's phases.
const RECORD: usize = Phase::COUNT;
use crate::math::Vec3;
use crate::scene::Scene;
use crate::world::World;

crate::choice! {
    /// How a run ended.
    pub enum RunStatus {
        /// Every tick of the scene's duration.
        Completed = "completed",
        /// Stopped from outside (Ctrl-C, SIGTERM, SIGHUP); the files are closed and readable.
        Interrupted = "interrupted",
        /// Numerically wrong, or a file could not be written: `error` says where and when.
        Failed = "failed",
    }
}

/// Mean wall time per tick of each phase [µs].
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct PhaseTimes {
    /// Reading every robot's own sensors.
    pub sense_us: f64,
    /// The agents' own steps (controllers and estimators).
    pub agents_us: f64,
    /// Delivering their messages along the graph.
    pub bus_us: f64,
    /// Keeping the truth of the state the sensors saw (for the signals).
    pub truth_us: f64,
    /// Saturating and applying the torques.
    pub actuate_us: f64,
    /// The scripted human's force.
    pub human_us: f64,
    /// The engine's step (rapier or analytic).
    pub physics_us: f64,
    /// The tick's signals (the estimates against the truth, the step's truth), their rows to
    /// metrics.csv and the `.rrd`, and the summary's accumulators.
    pub record_us: f64,
    /// The analytic reference of `comanip compare` (0 otherwise).
    pub compare_us: f64,
    /// The sum of the phases.
    pub total_us: f64,
}

/// Tick-time statistics of a `--realtime` run.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RealtimeStats {
    /// Ticks that ended after their wall-clock deadline.
    pub missed_deadlines: u64,
    /// The tick's wall time [µs]: median, 99th percentile, maximum.
    pub tick_time_p50_us: f64,
    pub tick_time_p99_us: f64,
    pub tick_time_max_us: f64,
}

/// `summary.json`. Keys carry their unit (`_m`, `_s`, `_N`, `_Nm`), hence the casing.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[allow(non_snake_case)]
pub struct Summary {
    /// The scene's `name`.
    pub scene: String,
    /// The scene's `seed`.
    pub seed: u64,
    /// Number of robots N.
    pub robots: usize,
    /// How the run ended: `completed`, `interrupted` or `failed`.
    pub status: RunStatus,
    /// Why it failed, naming the tick, the robot and the quantity (null otherwise).
    pub error: Option<String>,
    /// What the agents run, in words.
    pub controller: String,
    /// Ticks completed, and the simulated time they span [s].
    pub ticks: u64,
    pub sim_time_s: f64,
    /// Wall time of the tick loop [s], and simulated over wall time.
    pub wall_time_s: f64,
    pub real_time_factor: f64,
    /// The largest grasp separation [m] and rotation [rad] of any fixed grasp joint, the largest
    /// distance of the object from its start [m], and the largest Newton–Euler residual on the
    /// object (force [N], moment [N·m]) over the run.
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
    /// Messages the bus delivered along the graph, and lost (`graph.loss_probability`).
    pub messages_delivered: u64,
    pub messages_lost: u64,
    /// Agents in their own processes (`--agents processes` or `external`): each robot's link.
    pub transport: Option<Vec<crate::sim::host::TransportStats>>,
    /// Worst robot, mean of ‖^iĥ_h − h_h‖ over the last simulated second [N].
    pub human_wrench_est_error_final_N: Option<f64>,
    /// First time after which every robot's ‖^iĥ_h − h_h‖ stays within the band (null: never).
    pub human_wrench_est_settle_s: Option<f64>,
    /// The band of `human_wrench_est_settle_s` (`record.estimate_band_N`) [N].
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
    /// The channel: `graph.delay_ticks` and `graph.loss_probability`.
    pub message_delay_ticks: usize,
    pub message_loss_probability: f64,
    /// Mean wall time per tick of each phase of the tick.
    pub phase_us_per_tick: PhaseTimes,
    /// Tick-time statistics of a `--realtime` run.
    pub realtime: Option<RealtimeStats>,
    /// rapier vs analytic grasp wrenches (`comanip compare` only).
    #[serde(flatten)]
    pub compare: Option<crate::sim::compare::CompareSummary>,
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
        crate::math::nearest_rank(&v, q)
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
    use crate::scene::{FollowerObserver, LeaderLayer, LowLevelLaw};
    let leader = match scene.team.leader_layer {
        LeaderLayer::SharedControl => {
            "leader: human RLS (13)-(17) + admittance (18) / LQT (20)-(25) on the virtual object (8)"
        }
        LeaderLayer::Reference => "leader: publishes x_v = x_r,d",
    };
    let followers = match scene.gains.follower.follower_observer {
        FollowerObserver::FiniteTime => "observer (39)",
        FollowerObserver::Relay => "synchronised relay of x_v",
    };
    let low = match (scene.team.low_level, scene.gains.adaptive.adaptation) {
        (LowLevelLaw::Adaptive, true) => "adaptive (41)-(47), parameter update on",
        (LowLevelLaw::Adaptive, false) => "adaptive (41)-(47), parameter update off",
        (LowLevelLaw::Track, _) => {
            "joint-space tracking of x_v (differential IK + computed torque)"
        }
        (LowLevelLaw::Hold, _) => {
            "hold (joint PD + gravity compensation + 1/N of the object's weight)"
        }
    };
    format!("wrench observer (28)-(38); {leader}; followers: {followers}; low level: {low}")
}

/// Accumulates the shared-motion means of the summary (Figs. 11–16).
#[derive(Default)]
struct MotionStats {
    /// ‖f_h‖, ‖p_h − p_h,d‖, ‖ṗ_h‖ (with a human).
    human: [Mean; 3],
    /// ‖u_v‖ of the leader's layer, and its largest value.
    u: Mean,
    u_max: f64,
    /// ‖p̈_v‖ of the leader's χ_v.
    a: Mean,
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
    fn add(&mut self, tick: u64, e: &TickSignals, in_last_second: bool, band: f64) {
        if e.human_est_error.iter().any(|&x| x > band) {
            self.last_violation = Some(tick);
        }
        if in_last_second {
            if self.last_second_sums.is_empty() {
                self.last_second_sums = vec![[0.0; 4]; e.human_est_error.len()];
            }
            for (i, s) in self.last_second_sums.iter_mut().enumerate() {
                s[0] += e.human_est_error[i];
                s[1] += e.internal_est_error[i];
                s[2] += e.chi_est_error[i];
                s[3] += e.chi_est_parts[i][0];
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

/// The largest grasp separation and rotation, object displacement and Newton–Euler residual
/// over the run.
#[derive(Default)]
struct Extremes {
    separation_m: f64,
    rotation_rad: f64,
    displacement_m: f64,
    residual_force_n: f64,
    residual_moment_nm: f64,
}

/// A running mean: Σ and count.
#[derive(Clone, Copy, Default)]
struct Mean {
    sum: f64,
    ticks: u64,
}

impl Mean {
    fn add(&mut self, v: f64) {
        self.sum += v;
        self.ticks += 1;
    }
    fn mean(&self) -> Option<f64> {
        (self.ticks > 0).then(|| self.sum / self.ticks as f64)
    }
}

/// How a run ended, for [`SummaryBuilder::finish`].
pub struct Ending {
    pub status: RunStatus,
    pub error: Option<String>,
    /// Ticks completed.
    pub ticks: u64,
    pub wall_time_s: f64,
    pub realtime: Option<RealtimeStats>,
}

/// Builds `summary.json` from a run's ticks ([`SummaryBuilder::observe`]): their
/// [`TickSignals`], the same values the recording writes, reduced over the run.
pub struct SummaryBuilder {
    dt_s: f64,
    band_n: f64,
    human_enabled: bool,
    p_hd: Vec3,
    initial_position: Vec3,
    /// First tick of the last second, of the percentiles (after the first second), and of the
    /// maximum ĥ_h error (after `gains.observer_settle_s`).
    last_second_from: u64,
    after_first_second: u64,
    settle_tick: u64,
    estimates: EstimateStats,
    params: Mean,
    params_xy: Mean,
    z_error: Mean,
    track: TrackingStats,
    motion: MotionStats,
    h_int_samples: Samples,
    human_err_samples: Vec<Samples>,
    human_err_max: Option<f64>,
    saturation_ticks: Vec<u64>,
    velocity_limit_ticks: Vec<u64>,
    extremes: Extremes,
    /// Σ of each [`Phase`]'s wall time, then the recording's (`RECORD`).
    phase_totals: [Duration; Phase::COUNT + 1],
}

impl SummaryBuilder {
    pub fn new(scene: &Scene, world: &World) -> SummaryBuilder {
        let n = world.robots();
        let per_second = (1.0 / scene.physics.dt_s).round() as u64;
        SummaryBuilder {
            dt_s: scene.physics.dt_s,
            band_n: scene.record.estimate_band_N,
            human_enabled: scene.human.enabled,
            p_hd: Vec3::from(scene.human.desired_position_m),
            initial_position: world.object_pose().translation.vector,
            last_second_from: scene.ticks().saturating_sub(per_second),
            after_first_second: per_second,
            settle_tick: (scene.gains.leader.observer_settle_s / scene.physics.dt_s).round() as u64,
            estimates: EstimateStats::default(),
            params: Mean::default(),
            params_xy: Mean::default(),
            z_error: Mean::default(),
            track: TrackingStats::default(),
            motion: MotionStats::default(),
            h_int_samples: Samples::default(),
            human_err_samples: (0..n).map(|_| Samples::default()).collect(),
            human_err_max: None,
            saturation_ticks: vec![0; n],
            velocity_limit_ticks: vec![0; n],
            extremes: Extremes::default(),
            phase_totals: [Duration::ZERO; Phase::COUNT + 1],
        }
    }

    /// One tick: its signals (estimates, tracking, the step's truth), what the sensors saw,
    /// the effort, and the world after the step.
    pub fn observe(&mut self, r: &TickReport, e: &TickSignals, seen: &Seen, world: &World) {
        let tick = r.index;
        let last_second = tick >= self.last_second_from;
        self.estimates.add(tick, e, last_second, self.band_n);
        if tick >= self.after_first_second {
            for (samples, x) in self.human_err_samples.iter_mut().zip(&e.human_est_error) {
                samples.0.push(*x);
            }
        }
        if tick >= self.settle_tick && self.human_enabled {
            let worst = e.human_est_error.iter().copied().fold(0.0, f64::max);
            self.human_err_max = Some(self.human_err_max.map_or(worst, |m| m.max(worst)));
        }
        for (count, limited) in self
            .velocity_limit_ticks
            .iter_mut()
            .zip(&e.velocity_limited)
        {
            *count += u64::from(*limited);
        }
        if let Some(l) = e.leader.as_ref().filter(|_| e.leader_fresh) {
            if last_second {
                self.params
                    .add(human_params_rel_error(&l.layer.pi_hat, &seen.pi_true));
                self.params_xy
                    .add(human_params_rel_error_xy(&l.layer.pi_hat, &seen.pi_true));
            }
            let u = l.layer.u_v.norm();
            self.motion.u.add(u);
            self.motion.u_max = self.motion.u_max.max(u);
        }
        let (p_h, v_h) = (seen.p_h, seen.v_h);
        if self.human_enabled {
            let values = [seen.human_force_norm, (p_h - self.p_hd).norm(), v_h.norm()];
            for (mean, v) in self.motion.human.iter_mut().zip(values) {
                mean.add(v);
            }
        }
        if let Some(t) = e.tracking {
            self.motion.a.add(t.acceleration_mps2);
            self.track
                .add(t.pos_m, t.vel_mps, e.internal_stacked, last_second);
            if tick >= self.after_first_second {
                self.h_int_samples.0.push(e.internal_stacked);
            }
            if last_second {
                self.z_error.add(t.z_m);
            }
        }
        for (i, (norm, saturated)) in r.torque_norms.iter().zip(&r.saturated).enumerate() {
            self.saturation_ticks[i] += u64::from(*saturated);
            self.track.control_norm_max = self.track.control_norm_max.max(*norm);
        }
        self.track.control_norm_sum += r.torque_norms.iter().map(|t| t * t).sum::<f64>().sqrt();
        for (total, d) in self.phase_totals.iter_mut().zip(&r.phases) {
            *total += *d;
        }
        let x = &mut self.extremes;
        for (d, a) in &e.truth.separations {
            x.separation_m = x.separation_m.max(*d);
            x.rotation_rad = x.rotation_rad.max(*a);
        }
        let moved = (world.object_pose().translation.vector - self.initial_position).norm();
        x.displacement_m = x.displacement_m.max(moved);
        let res = e.truth.newton_residual;
        x.residual_force_n = x.residual_force_n.max(res.fixed_rows::<3>(0).norm());
        x.residual_moment_nm = x.residual_moment_nm.max(res.fixed_rows::<3>(3).norm());
    }

    /// Wall time spent recording one tick.
    pub fn add_record_time(&mut self, d: Duration) {
        self.phase_totals[RECORD] += d;
    }

    fn phase_times(&self, ticks: u64) -> PhaseTimes {
        let per_tick = |d: Duration| {
            if ticks > 0 {
                d.as_secs_f64() * 1e6 / ticks as f64
            } else {
                0.0
            }
        };
        let p = self.phase_totals.map(per_tick);
        PhaseTimes {
            sense_us: p[Phase::Sense as usize],
            agents_us: p[Phase::Agents as usize],
            bus_us: p[Phase::Bus as usize],
            truth_us: p[Phase::Truth as usize],
            actuate_us: p[Phase::Actuate as usize],
            human_us: p[Phase::Human as usize],
            physics_us: p[Phase::Physics as usize],
            compare_us: p[Phase::Compare as usize],
            record_us: p[RECORD],
            total_us: p.iter().sum(),
        }
    }

    pub fn finish(self, end: Ending, scene: &Scene, sim: &Simulation) -> Summary {
        let done = end.ticks;
        let sim_time = done as f64 * self.dt_s;
        let wall = end.wall_time_s;
        let (est, track, motion, x) = (&self.estimates, &self.track, &self.motion, &self.extremes);
        Summary {
            scene: scene.name.clone(),
            seed: scene.seed,
            robots: sim.world.robots(),
            status: end.status,
            error: end.error,
            controller: controller_description(scene),
            ticks: done,
            sim_time_s: sim_time,
            wall_time_s: wall,
            real_time_factor: if wall > 0.0 { sim_time / wall } else { 0.0 },
            max_grasp_separation_m: x.separation_m,
            max_grasp_rotation_rad: x.rotation_rad,
            max_object_displacement_m: x.displacement_m,
            max_newton_residual_force_N: x.residual_force_n,
            max_newton_residual_moment_Nm: x.residual_moment_nm,
            saturation_ticks: self.saturation_ticks.clone(),
            velocity_limit_ticks: self.velocity_limit_ticks.clone(),
            messages_delivered: sim.host.message_counts().0,
            messages_lost: sim.host.message_counts().1,
            transport: sim.host.transport(),
            human_wrench_est_error_final_N: est.final_worst(0),
            human_wrench_est_settle_s: match est.last_violation {
                None => Some(0.0),
                Some(k) if k + 1 < done => Some((k + 1) as f64 * self.dt_s),
                Some(_) => None,
            },
            human_wrench_est_band_N: self.band_n,
            internal_wrench_est_error_final_N: est.final_worst(1),
            trajectory_est_error_final: est.final_worst(2),
            trajectory_est_pose_error_final: est.final_worst(3),
            message_delay_ticks: scene.graph.delay_ticks,
            message_loss_probability: scene.graph.loss_probability,
            phase_us_per_tick: self.phase_times(done),
            realtime: end.realtime,
            compare: sim.comparison().and_then(|c| c.summary()),
            t_confidence_s: sim.host.telemetry()[sim.leader].t_confidence,
            internal_wrench_error_final_N: track.final_mean(2),
            internal_wrench_error_rms_N: track.rms(2),
            internal_wrench_error_p50_N: self.h_int_samples.quantile(0.5),
            tracking_error_z_final_m: self.z_error.mean(),
            human_wrench_est_error_p90_N: self
                .human_err_samples
                .iter()
                .filter_map(|s| s.quantile(0.9))
                .reduce(f64::max),
            human_wrench_est_error_max_N: self.human_err_max,
            tracking_error_pos_final_m: track.final_mean(0),
            tracking_error_vel_final_mps: track.final_mean(1),
            tracking_error_pos_rms_m: track.rms(0),
            tracking_error_vel_rms_mps: track.rms(1),
            control_norm_max: track.control_norm_max,
            control_norm_mean: track.control_norm_sum / done.max(1) as f64,
            human_force_mean_N: motion.human[0].mean(),
            human_target_distance_mean_m: motion.human[1].mean(),
            object_speed_mean_mps: motion.human[2].mean(),
            virtual_acceleration_mean_mps2: motion.a.mean(),
            virtual_input_norm_mean: motion.u.mean(),
            virtual_input_norm_max: (motion.u.ticks > 0).then_some(motion.u_max),
            adaptation: (scene.team.low_level == crate::scene::LowLevelLaw::Adaptive)
                .then_some(scene.gains.adaptive.adaptation),
            human_params_rel_error_final: self.params.mean(),
            human_params_rel_error_xy_final: self.params_xy.mean(),
        }
    }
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
