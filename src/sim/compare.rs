//! rapier vs the analytic reference, tick by tick: at rapier's state and with the same torques
//! and human force, the Udwadia–Kalaba grasp wrenches against the ones rapier's joint impulses
//! give over the step that follows.
//!
//! The moments are compared at two points. At Σ_h, the common point of the paper's grasp
//! matrix and of the internal wrench (7): there a grasp's moment is small (the robots' moments
//! about the human's hand nearly cancel the object's weight, ~1 N·m RMS), and a force error Δf
//! at the grasp shows as r × Δf with r ≈ 1–2 m. And at each grasp's own point, where the weld
//! acts: that is the constraint solver's moment itself, free of the force error's lever.
//!
//! What the comparison sees (`tests/analytic.rs`; the figures in docs/study.md): with
//! rapier's own semi-implicit Coriolis step (`physics.coriolis = "implicit"`) every grasp force
//! is off in proportion to the object's acceleration; with the explicit step (the default)
//! what is left sits in the few ticks after a step of the torques, where the joint solver's
//! warm start is off.

use serde::Serialize;

use crate::analytic::{UkSolution, internal_wrenches, solve};
use crate::math::{Vec3, Vec6};
use crate::world::World;
use nalgebra::DVector;

/// Per-tick errors, per grasp.
#[derive(Clone, Debug, Default)]
pub struct CompareTick {
    /// ‖f_rapier − f_analytic‖ [N] and ‖m_rapier − m_analytic‖ [N·m] at Σ_h, per grasp.
    pub force_error: Vec<f64>,
    pub moment_error: Vec<f64>,
    /// ‖m_rapier − m_analytic‖ [N·m] about the grasp's own point, per grasp.
    pub grasp_moment_error: Vec<f64>,
    /// ‖h_int,rapier − h_int,analytic‖ worst grasp.
    pub internal_error: f64,
}

/// Accumulated comparison figures (the summary's `compare_*` keys).
#[derive(Clone, Debug, Default)]
pub struct CompareStats {
    ticks: u64,
    /// The force, the moment at Σ_h and the moment about the grasp's own point.
    force: ErrorStats,
    moment: ErrorStats,
    grasp_moment: ErrorStats,
    internal_sq: f64,
    pub min_rank_deficit: usize,
}

/// One compared quantity, per grasp: Σ error², max error and Σ ‖rapier's value‖².
#[derive(Clone, Debug, Default)]
struct ErrorStats {
    sq: Vec<f64>,
    max: Vec<f64>,
    mag_sq: Vec<f64>,
}

impl ErrorStats {
    fn add(&mut self, grasps: usize, i: usize, error: f64, magnitude_sq: f64) {
        if self.sq.is_empty() {
            *self = ErrorStats {
                sq: vec![0.0; grasps],
                max: vec![0.0; grasps],
                mag_sq: vec![0.0; grasps],
            };
        }
        self.sq[i] += error * error;
        self.max[i] = self.max[i].max(error);
        self.mag_sq[i] += magnitude_sq;
    }

    /// The worst grasp's RMS (`max = false`) or maximum error over `ticks`, relative to its
    /// RMS value.
    fn worst(&self, ticks: f64, max: bool) -> f64 {
        (0..self.sq.len())
            .map(|i| {
                let rms_mag = (self.mag_sq[i] / ticks).sqrt().max(1e-12);
                if max {
                    self.max[i] / rms_mag
                } else {
                    (self.sq[i] / ticks).sqrt() / rms_mag
                }
            })
            .fold(0.0, f64::max)
    }
}

#[derive(Clone, Debug, Serialize, serde::Deserialize)]
#[allow(non_snake_case)]
pub struct CompareSummary {
    /// rapier against Udwadia–Kalaba, worst grasp, relative to its RMS wrench: force RMS and
    /// max, moment (at Σ_h) RMS and max, the moment about the grasp's own point RMS and max;
    /// the internal wrench's RMS difference [N].
    pub compare_force_rms_rel: f64,
    pub compare_force_max_rel: f64,
    pub compare_moment_rms_rel: f64,
    pub compare_moment_max_rel: f64,
    pub compare_grasp_moment_rms_rel: f64,
    pub compare_grasp_moment_max_rel: f64,
    pub compare_internal_rms_N: f64,
    /// Ticks at which the constraint Jacobian was rank deficient (a singular chain).
    pub compare_singular_ticks: u64,
    /// The statistics skip this first stretch [s]: rapier's PGS starts without warm-start
    /// impulses, and its first few steps are off by up to ~1 N·m (the plots show them).
    pub compare_warmup_s: f64,
}

/// Length of the warm-up the statistics skip [s].
pub const WARMUP_S: f64 = 0.05;

/// The comparison of one run.
#[derive(Default)]
pub struct Comparison {
    pending: Option<(UkSolution, Vec3)>,
    pub stats: CompareStats,
    singular_ticks: u64,
}

impl Comparison {
    pub fn new() -> Self {
        Comparison {
            pending: None,
            stats: CompareStats::default(),
            singular_ticks: 0,
        }
    }

    /// Before the physics step: the analytic solution at rapier's state and torques.
    pub fn before_step(&mut self, world: &World, torques: &[DVector<f64>]) {
        let f_h = world.state().human_wrench.fixed_rows::<3>(0).into_owned();
        let sol = solve(
            &world.model().team,
            &world.state().chain,
            torques,
            &f_h,
            None,
        );
        if sol.singular() {
            if self.singular_ticks == 0 {
                tracing::warn!(
                    "tick {}: the grasp constraint Jacobian has rank {} < {} (singular chain)",
                    world.tick(),
                    sol.rank,
                    sol.rows
                );
            }
            self.singular_ticks += 1;
        }
        self.pending = Some((sol, world.human_point().0));
    }

    /// After the step: compare with what rapier measured.
    #[allow(clippy::needless_range_loop)] // grasps index parallel arrays
    pub fn after_step(&mut self, world: &World) -> CompareTick {
        let Some((sol, p_h)) = self.pending.take() else {
            return CompareTick::default();
        };
        let analytic = sol.wrenches_at(&p_h);
        let rapier = &world.state().grasp_wrenches;
        let n = rapier.len();
        let s = &mut self.stats;
        // The statistics skip the warm-up; the ticks' errors are plotted from the start.
        let counted = world.time_s() > WARMUP_S;
        let top = |h: &Vec6| h.fixed_rows::<3>(0).into_owned();
        let bot = |h: &Vec6| h.fixed_rows::<3>(3).into_owned();
        // m_G = m_h + (p_h − p_G) × f: the moment about grasp G's point.
        let x_o = world.object_pose();
        let at_grasp = |i: usize, h: &Vec6| {
            let p_g = (x_o * world.model().team.grasp_frames[i].1)
                .translation
                .vector;
            bot(h) + (p_h - p_g).cross(&top(h))
        };
        let mut tick = CompareTick::default();
        for i in 0..n {
            let fe = (top(&rapier[i]) - top(&analytic[i])).norm();
            let me = (bot(&rapier[i]) - bot(&analytic[i])).norm();
            let (m_r, m_a) = (at_grasp(i, &rapier[i]), at_grasp(i, &analytic[i]));
            let ge = (m_r - m_a).norm();
            tick.force_error.push(fe);
            tick.moment_error.push(me);
            tick.grasp_moment_error.push(ge);
            if counted {
                s.force.add(n, i, fe, top(&rapier[i]).norm_squared());
                s.moment.add(n, i, me, bot(&rapier[i]).norm_squared());
                s.grasp_moment.add(n, i, ge, m_r.norm_squared());
            }
        }

        let ir = internal_wrenches(rapier);
        let ia = internal_wrenches(&analytic);
        tick.internal_error = ir
            .iter()
            .zip(&ia)
            .map(|(a, b)| (a - b).norm())
            .fold(0.0, f64::max);
        if counted {
            s.internal_sq += tick.internal_error * tick.internal_error;
            s.ticks += 1;
        }
        tick
    }

    pub fn summary(&self) -> Option<CompareSummary> {
        let s = &self.stats;
        if s.ticks == 0 {
            return None;
        }
        let t = s.ticks as f64;
        Some(CompareSummary {
            compare_force_rms_rel: s.force.worst(t, false),
            compare_force_max_rel: s.force.worst(t, true),
            compare_moment_rms_rel: s.moment.worst(t, false),
            compare_moment_max_rel: s.moment.worst(t, true),
            compare_grasp_moment_rms_rel: s.grasp_moment.worst(t, false),
            compare_grasp_moment_max_rel: s.grasp_moment.worst(t, true),
            compare_internal_rms_N: (s.internal_sq / t).sqrt(),
            compare_singular_ticks: self.singular_ticks,
            compare_warmup_s: WARMUP_S,
        })
    }
}
