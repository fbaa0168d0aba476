//! The leader's shared-control layer (Fig. 3, blue blocks): the human-impedance RLS with its
//! confidence index, and the virtual object driven by the admittance (I_c = 0) or the LQT
//! (I_c = 1). Its output is χ_v, which the leader publishes.
//!
//! A choice not in the paper (`gains.lqt_blend_s`): at t_c the LQT's
//! input takes over from the admittance's linearly, u_v = (1 − β)u_adm + β u_LQT with β going
//! from 0 to 1 over that time, instead of in one tick. The instant switch steps the team's
//! internal wrenches, and every ^iĥ_h moves by N times its robot's step faster than the
//! consensus (35) follows, and the worst ĥ_h error after the observer's settling jumps; the
//! blend keeps it in the band `tests/adaptive.rs` asserts.
//!
//! Another (`gains.human_input_ramp_s`): the admittance's human input γ(^lĥ_h) fades in
//! linearly after `observer_settle_s` instead of switching on at once. The step asks the
//! virtual object for its full acceleration in one tick, the robots' torques step with it, and
//! rapier's joint solver, warm-started from the tick before, misses the grasp forces for a few
//! ticks (`tests/analytic.rs`, `the_compare_needs_the_explicit_step_and_the_fade_in`). The
//! departure from the letter that remains here is `admittance_filter_s` (the letter, 0,
//! diverges: `tests/adaptive.rs`, `the_letter_fails_where_the_study_departs_from_it`).

use super::human_rls::{HumanRls, Pi, split};
use super::lqt::{Feedforward, Lqt, LqtWeights, VirtualObject, dead_zone};
use super::reference::Reference;
use super::trajectory_observer::Chi;
use crate::math::{Vec3, Vec6};

/// The plausible human arm the LQT's weights are built from (the estimate is projected on it
/// in `SharedControl::step`): a human arm's stiffness per axis stays well below this [N/m],
const PLAUSIBLE_STIFFNESS_N_PER_M: f64 = 1e4;
/// its damping per axis below this [N·s/m],
const PLAUSIBLE_DAMPING_NS_PER_M: f64 = 1e3;
/// and its target within this of the virtual object along each axis [m].
const PLAUSIBLE_TARGET_M: f64 = 10.0;

/// The leader's shared-control layer (keys of `[gains]`; defaults: the paper's Table 2): the
/// virtual object (8), the LQT (9)–(25), the admittance (18)–(19) and the human RLS (15)–(17).
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct SharedControlGains {
    /// Virtual inertia M_v, diagonal (eq. 8) [kg, kg·m²].
    pub m_v: [f64; 6],
    /// Admittance damping D_v, diagonal (eq. 18) [N·s/m, N·m·s].
    pub d_v: [f64; 6],
    /// Dead-zone gain K_γ (eq. 19), scalar times I₆.
    pub k_gamma: f64,
    /// Dead-zone threshold t_h (eq. 19) [N].
    pub t_h: f64,
    /// Human effort weight R_h (eq. 9), scalar times I₃.
    pub r_h: f64,
    /// Virtual input weight R_v (eq. 9), scalar times I₆.
    pub r_v: f64,
    /// Robots' tracking weight Q_r,d, diagonal (eq. 9), 12 entries.
    pub q_rd: [f64; 12],
    /// The paper's shorthands of Section 5, for sweeps: Q_r,d = diag{Q_r,p I₃, Q_r,o I₃,
    /// Q_r,p I₃, Q_r,o I₃} and M_v = diag{M_v,p I₃, M_v,o I₃}. When given, they overwrite the
    /// matching entries of `q_rd` and `m_v` (so `--set-grid gains.q_rp=10,500` works).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub q_rp: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub q_ro: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub m_vp: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub m_vo: Option<f64>,
    /// Human target weight W_h,d (eq. 10), scalar times I₆.
    pub w_hd: f64,
    /// RLS forgetting factor λ (eq. 15).
    pub lambda: f64,
    /// RLS initial covariance P₀ (eq. 15), scalar times I₉.
    pub p0: f64,
    /// Excitation threshold α (eq. 16).
    pub alpha: f64,
    /// Error threshold ε̄ (eq. 17) [N].
    pub eps_bar: f64,
    /// Excitation window Δ (eq. 17) [s].
    pub delta_s: f64,
    /// How v of (24) is computed: `exosystem` (exact, for the circle or a constant target) or
    /// `quasi_static`.
    pub lqt_feedforward: Feedforward,
    /// The leader ignores its human-wrench estimate for this long after the start [s]: the
    /// finite time T_h of Lemma 2 in which the observer converges. A scene that does not set
    /// it gets max(50 ms, its multiple of the consensus's slowest time constant) from its
    /// graph and delay (`control::network`).
    pub observer_settle_s: f64,
    /// The admittance's human input fades in linearly over this time after
    /// `observer_settle_s` [s] (0: a step).
    pub human_input_ramp_s: f64,
    /// Time constant of the low-pass through which the admittance (18) reads ^lĥ_h [s]. A
    /// scene that does not set it gets max(0.2 s, its multiple of the consensus's slowest time
    /// constant) from its graph and delay (`control::network`).
    pub admittance_filter_s: f64,
    /// At t_c the LQT's input takes over from the admittance's linearly over this time [s]
    /// (0: at once, the letter of (17)–(25)).
    pub lqt_blend_s: f64,
    /// Relative change of the LQT weights that triggers a new Riccati solve.
    pub lqt_resolve_tolerance: f64,
    /// Bound on the virtual object's translational acceleration ‖p̈_v‖ [m/s²] (0: none).
    pub virtual_accel_limit_mps2: f64,
    /// Once the confidence index (17) has risen it stays 1 (see `control::human_rls`);
    /// `false` is the literal reading of (17).
    pub confidence_latch: bool,
}

impl Default for SharedControlGains {
    fn default() -> Self {
        SharedControlGains {
            m_v: [2.0, 2.0, 2.0, 1.0, 1.0, 1.0],
            d_v: [10.0, 10.0, 10.0, 8.0, 8.0, 8.0],
            k_gamma: 0.3,
            t_h: 1.0,
            r_h: 0.5,
            r_v: 0.1,
            q_rd: [
                2500.0, 2500.0, 2500.0, 10.0, 10.0, 10.0, 2500.0, 2500.0, 2500.0, 10.0, 10.0, 10.0,
            ],
            q_rp: None,
            q_ro: None,
            m_vp: None,
            m_vo: None,
            w_hd: 1.0,
            lambda: 0.998,
            p0: 1e4,
            alpha: 0.1,
            eps_bar: 0.5,
            delta_s: 0.2,
            lqt_feedforward: Feedforward::Exosystem,
            observer_settle_s: 0.05,
            human_input_ramp_s: 0.0,
            admittance_filter_s: 0.0,
            lqt_blend_s: 0.0,
            lqt_resolve_tolerance: 1e-3,
            virtual_accel_limit_mps2: 0.0,
            confidence_latch: true,
        }
    }
}

impl SharedControlGains {
    /// Its keys' ranges (`scene::validate` names a refusal `gains.<field>`).
    pub fn check(&self) -> crate::checks::Checked {
        crate::check_fields!(self;
        positive: [r_v, r_h, p0, alpha, eps_bar, delta_s, lqt_resolve_tolerance];
        non_negative: [
            virtual_accel_limit_mps2,
            observer_settle_s,
            k_gamma,
            t_h,
            w_hd,
            admittance_filter_s,
            human_input_ramp_s,
        ])?;
        if !(self.lambda > 0.0 && self.lambda <= 1.0) {
            return Err(crate::checks::Refusal::new(
                "lambda",
                format!(
                    "expected a forgetting factor in (0, 1], found {}",
                    self.lambda
                ),
            ));
        }
        // The Section 5 shorthands (already written into m_v and q_rd) under their own key.
        for (field, v) in [
            ("q_rp", self.q_rp),
            ("q_ro", self.q_ro),
            ("m_vp", self.m_vp),
            ("m_vo", self.m_vo),
        ] {
            if let Some(v) = v {
                crate::checks::positive(field, &v)?;
            }
        }
        crate::check_fields!(self;
        non_negative_entries: [d_v, q_rd];
        positive_entries: [m_v])
    }
}

impl SharedControlGains {
    /// The LQT's weights (Table 2) with a human estimate (k_h, d_h, p_h,d).
    pub fn lqt_weights(&self, k_h: Vec3, d_h: Vec3, p_hd: Vec3) -> LqtWeights {
        LqtWeights {
            q_rd: self.q_rd,
            r_v: self.r_v,
            m_v: self.m_v,
            w_hd: self.w_hd,
            r_h: self.r_h,
            k_h,
            d_h,
            p_hd,
        }
    }

    /// Writes `q_rp`, `q_ro`, `m_vp`, `m_vo` (when given) into `q_rd` and `m_v`.
    pub fn apply_shorthands(&mut self) {
        for (value, entries) in [
            (self.q_rp, [0, 1, 2, 6, 7, 8]),
            (self.q_ro, [3, 4, 5, 9, 10, 11]),
        ] {
            if let Some(v) = value {
                entries.iter().for_each(|&k| self.q_rd[k] = v);
            }
        }
        for (value, entries) in [(self.m_vp, [0, 1, 2]), (self.m_vo, [3, 4, 5])] {
            if let Some(v) = value {
                entries.iter().for_each(|&k| self.m_v[k] = v);
            }
        }
    }
}

/// What the layer exposes for plots.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct SharedControlTelemetry {
    /// π̂_h and the human regressor's a-priori error ‖e‖ [N].
    pub pi_hat: [f64; 9],
    pub rls_error: f64,
    pub excitation: f64,
    pub confident: bool,
    /// x_r,d(t) (the robots' desired pose of Σ_h).
    pub x_rd: Vec6,
    /// LQT gains per coordinate [K_pos, K_vel] (zeros before the first solve).
    pub gains: [[f64; 2]; 6],
    /// Riccati solves so far.
    pub solves: u64,
    /// The virtual object's input u_v applied this tick (eq. 8, after the acceleration
    /// bound) [N, N·m].
    pub u_v: Vec6,
}

pub struct SharedControl {
    rls: HumanRls,
    virt: VirtualObject,
    reference: Reference,
    lqt: Option<(Lqt, LqtWeights)>,
    mode: Feedforward,
    tolerance: f64,
    /// The true human for the LQT (`gains.lqt_true_human`, the paper's p_v*): an oracle.
    oracle: Option<crate::model::human::HumanModel>,
    gains: SharedControlGains,
    /// First time I_c became 1 [s].
    pub t_confidence: Option<f64>,
    /// ^lĥ_h, p_h and ṗ_h low-passed (see `step`).
    h_filtered: Vec6,
    p_filtered: Vec3,
    v_filtered: Vec3,
    filter_started: bool,
    pub telemetry: SharedControlTelemetry,
}

impl SharedControl {
    /// The leader's layer: `prior` is its π̂_h(0), `initial` Σ_h's pose at t = 0 as
    /// `[p; rotation vector]`, `oracle` the true human for the LQT (the paper's p_v*).
    pub fn new(
        gains: &SharedControlGains,
        dt_s: f64,
        prior: [f64; 9],
        reference: Reference,
        initial: Vec6,
        oracle: Option<crate::model::human::HumanModel>,
    ) -> Self {
        let g = gains;
        SharedControl {
            rls: HumanRls::new(
                Pi::from_column_slice(&prior),
                g.p0,
                g.lambda,
                g.alpha,
                g.eps_bar,
                g.delta_s,
                dt_s,
            )
            .latched(g.confidence_latch),
            virt: VirtualObject::new(g.m_v, initial),
            reference,
            lqt: None,
            mode: g.lqt_feedforward,
            tolerance: g.lqt_resolve_tolerance,
            oracle,
            gains: g.clone(),
            t_confidence: None,
            h_filtered: Vec6::zeros(),
            p_filtered: Vec3::zeros(),
            v_filtered: Vec3::zeros(),
            filter_started: false,
            telemetry: SharedControlTelemetry::default(),
        }
    }

    /// One tick: estimate the human from the hand's motion (`p_h`, `v_h`, through the leader's
    /// own chain) and the leader's ^lĥ_h, choose u_v, integrate the virtual object. Returns
    /// χ_v valid at `t`.
    pub fn step(&mut self, t: f64, dt: f64, p_h: &Vec3, v_h: &Vec3, human_wrench: &Vec6) -> Chi {
        let g = &self.gains;
        if t < g.observer_settle_s {
            // Lemma 2 converges in finite time T_h: until then ^lĥ_h is not a measurement, and
            // feeding it to the admittance or the RLS would act on the observer's transient.
            let u = -Vec6::from(g.d_v).component_mul(&self.virt.xd);
            let chi = self.virt.chi(&u);
            self.virt.step(dt, &u);
            self.telemetry.x_rd = self.reference.chi(t)[0];
            self.telemetry.pi_hat = std::array::from_fn(|i| self.rls.pi[i]);
            return chi;
        }
        self.filter_inputs(dt, p_h, v_h, human_wrench);
        let (p_h, v_h) = (&self.p_filtered.clone(), &self.v_filtered.clone());
        let human_wrench = &self.h_filtered.clone();
        let f_h = human_wrench.fixed_rows::<3>(0).into_owned();
        let confident = self.rls.update(p_h, v_h, &f_h);
        if confident && self.t_confidence.is_none() {
            self.t_confidence = Some(t);
        }
        let u = if confident {
            self.refresh_lqt(t);
            match &self.lqt {
                Some((l, _)) => {
                    let lqt = l.input(
                        t,
                        &self.virt.x,
                        &self.virt.xd,
                        &self.reference,
                        &self.gains.q_rd,
                    );
                    // The LQT takes over from the admittance over `lqt_blend_s` after t_c.
                    let since = t - self.t_confidence.unwrap_or(t);
                    let beta = (since / self.gains.lqt_blend_s.max(1e-12)).clamp(0.0, 1.0);
                    if self.gains.lqt_blend_s > 0.0 && beta < 1.0 {
                        let adm = self.admittance(human_wrench, t);
                        adm + beta * (lqt - adm)
                    } else {
                        lqt
                    }
                }
                None => self.admittance(human_wrench, t),
            }
        } else {
            self.admittance(human_wrench, t)
        };
        let u = self.limit_acceleration(u);
        let chi = self.virt.chi(&u);
        self.virt.step(dt, &u);
        self.telemetry = SharedControlTelemetry {
            pi_hat: std::array::from_fn(|i| self.rls.pi[i]),
            rls_error: self.rls.last_error,
            excitation: self.rls.last_excitation,
            confident,
            x_rd: self.reference.chi(t)[0],
            gains: self.lqt.as_ref().map_or([[0.0; 2]; 6], |(l, _)| {
                std::array::from_fn(|j| [l.axes[j].k[0], l.axes[j].k[1]])
            }),
            solves: self.lqt.as_ref().map_or(0, |(l, _)| l.solves),
            u_v: u,
        };
        chi
    }

    /// The layer reads ^lĥ_h through a first-order low-pass (`admittance_filter_s`):
    /// unfiltered, its fast errors (^iĥ_h moves by N·Δh_int,i whenever the team's internal
    /// wrenches change) drive the light virtual object, the team follows, the internal wrenches
    /// change again (`tests/adaptive.rs` shows the letter diverging). The RLS gets the
    /// hand's position and velocity through the same filter, which keeps f = Y(p, ṗ)π exact
    /// for constant π (the filter is linear and time-invariant).
    fn filter_inputs(&mut self, dt: f64, p_h: &Vec3, v_h: &Vec3, human_wrench: &Vec6) {
        let a = (dt / self.gains.admittance_filter_s.max(dt)).min(1.0);
        if self.filter_started {
            self.h_filtered += a * (human_wrench - self.h_filtered);
            self.p_filtered += a * (p_h - self.p_filtered);
            self.v_filtered += a * (v_h - self.v_filtered);
        } else {
            (self.h_filtered, self.p_filtered, self.v_filtered) = (*human_wrench, *p_h, *v_h);
            self.filter_started = true;
        }
    }

    /// The LQT's weights (9)–(10) from the current π̂_h, projected to a plausible human arm,
    /// and a new Riccati solve when they changed by more than the tolerance.
    fn refresh_lqt(&mut self, t: f64) {
        let pi = match &self.oracle {
            Some(h) => Pi::from_column_slice(&h.parameters(t)),
            None => self.rls.pi,
        };
        // Parameter projection: the weights use the estimate clipped to a plausible human
        // arm (`PLAUSIBLE_*`): raw RLS estimates of unexcited axes can be anything, and a huge
        // weight would make the explicit virtual-object integration unstable.
        let (k_h, d_h, p_hd) = split(&pi);
        let here = self.virt.x.fixed_rows::<3>(0).into_owned();
        let finite = |v: &Vec3| v.iter().all(|x| x.is_finite());
        let k_h = if finite(&k_h) {
            k_h.map(|k| k.clamp(0.0, PLAUSIBLE_STIFFNESS_N_PER_M))
        } else {
            Vec3::zeros()
        };
        let d_h = if finite(&d_h) {
            d_h.map(|d| d.clamp(0.0, PLAUSIBLE_DAMPING_NS_PER_M))
        } else {
            Vec3::zeros()
        };
        let p_hd = if finite(&p_hd) {
            here + (p_hd - here).map(|e| e.clamp(-PLAUSIBLE_TARGET_M, PLAUSIBLE_TARGET_M))
        } else {
            here
        };
        let w = self.gains.lqt_weights(k_h, d_h, p_hd);
        let stale = self
            .lqt
            .as_ref()
            .is_none_or(|(_, old)| w.change(old) > self.tolerance);
        if stale {
            let solves = self.lqt.as_ref().map_or(0, |(l, _)| l.solves);
            match Lqt::solve(&w, &self.reference, self.mode) {
                Ok(mut l) => {
                    l.solves += solves;
                    self.lqt = Some((l, w));
                }
                Err(e) => {
                    tracing::warn!("t = {t:.3} s: LQT not solved ({e}); keeping the previous gains")
                }
            }
        }
    }

    /// Scales the translational part of u_v down so that ‖p̈_v‖ ≤ `virtual_accel_limit_mps2`
    /// (0: no limit). The paper's light virtual object (M_v,p = 2 kg) asks a 1.2 t team for
    /// the accelerations of a 2 kg body; the limit keeps x_v within what the robots realise.
    fn limit_acceleration(&self, mut u: Vec6) -> Vec6 {
        let g = &self.gains;
        if g.virtual_accel_limit_mps2 > 0.0 {
            let a = Vec3::from_fn(|j, _| u[j] / g.m_v[j]).norm();
            if a > g.virtual_accel_limit_mps2 {
                let k = g.virtual_accel_limit_mps2 / a;
                u.fixed_rows_mut::<3>(0).scale_mut(k);
            }
        }
        u
    }

    /// u_v = −D_v ẋ_v + γ(h_h) (18)–(19).
    fn admittance(&self, h: &Vec6, t: f64) -> Vec6 {
        let g = &self.gains;
        // The human's input fades in over `human_input_ramp_s` after the observer has settled,
        // so the virtual object does not ask the team for a step in acceleration.
        let fade = ((t - g.observer_settle_s) / g.human_input_ramp_s.max(1e-9)).clamp(0.0, 1.0);
        -Vec6::from(g.d_v).component_mul(&self.virt.xd) + fade * dead_zone(h, g.k_gamma, g.t_h)
    }
}
