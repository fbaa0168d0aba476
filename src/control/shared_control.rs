//! The leader's shared-control layer (Fig. 3, blue blocks): the human-impedance RLS with its
//! confidence index, and the virtual object driven by the admittance (I_c = 0) or the LQT
//! (I_c = 1). Its output is χ_v, which the leader publishes.

use rand_distr::{Distribution, Normal};

use super::human_rls::{HumanRls, Pi, split};
use super::lqt::{Feedforward, Lqt, LqtWeights, VirtualObject, dead_zone};
use super::reference::Reference;
use super::trajectory_observer::Chi;
use crate::math::{Vec3, Vec6};
use crate::scene::Scene;

/// What the layer exposes for plots.
#[derive(Clone, Debug, Default)]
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
    /// Use the true human parameters (from the scene) in the LQT: the paper's p_v*.
    oracle: Option<crate::model::human::HumanModel>,
    scene: Scene,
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
    /// `initial` is Σ_h's pose at t = 0 as `[p; rotation vector]`.
    pub fn new(scene: &Scene, reference: Reference, initial: Vec6) -> Self {
        let g = &scene.gains;
        // Initial estimate: the true π_h(0) perturbed by N(0, σ·|π_h,i|), seeded (Section 5).
        let truth = crate::model::human::HumanModel {
            spec: scene.human.clone(),
        }
        .parameters(0.0);
        let mut rng = crate::seeds::Stream::HumanPrior.rng(scene.seed);
        let pi0 = Pi::from_fn(|i, _| {
            let sd = scene.human.initial_estimate_error * truth[i].abs();
            truth[i]
                + if sd > 0.0 {
                    Normal::new(0.0, sd).map_or(0.0, |n| n.sample(&mut rng))
                } else {
                    0.0
                }
        });
        SharedControl {
            rls: HumanRls::new(
                pi0,
                g.p0,
                g.lambda,
                g.alpha,
                g.eps_bar,
                g.delta_s,
                scene.physics.dt_s,
            )
            .latched(g.confidence_latch),
            virt: VirtualObject::new(g.m_v, initial),
            reference,
            lqt: None,
            mode: g.lqt_feedforward,
            tolerance: g.lqt_resolve_tolerance,
            oracle: g.lqt_true_human.then(|| crate::model::human::HumanModel {
                spec: scene.human.clone(),
            }),
            scene: scene.clone(),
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
        let g = &self.scene.gains;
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
                Some((l, _)) => l.input(
                    t,
                    &self.virt.x,
                    &self.virt.xd,
                    &self.reference,
                    &self.scene.gains.q_rd,
                ),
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
    /// change again: measured to diverge within 10 ms. The RLS gets the hand's position and
    /// velocity through the same filter, which keeps f = Y(p, ṗ)π exact for constant π (the
    /// filter is linear and time-invariant).
    fn filter_inputs(&mut self, dt: f64, p_h: &Vec3, v_h: &Vec3, human_wrench: &Vec6) {
        let a = (dt / self.scene.gains.admittance_filter_s.max(dt)).min(1.0);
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
        // arm (0 ≤ k ≤ 10⁴ N/m, 0 ≤ d ≤ 10³ N·s/m, |p_h,d − x_v| ≤ 10 m): raw RLS estimates of
        // unexcited axes can be anything, and a huge weight would make the explicit
        // virtual-object integration unstable.
        let (k_h, d_h, p_hd) = split(&pi);
        let here = self.virt.x.fixed_rows::<3>(0).into_owned();
        let finite = |v: &Vec3| v.iter().all(|x| x.is_finite());
        let k_h = if finite(&k_h) {
            k_h.map(|k| k.clamp(0.0, 1e4))
        } else {
            Vec3::zeros()
        };
        let d_h = if finite(&d_h) {
            d_h.map(|d| d.clamp(0.0, 1e3))
        } else {
            Vec3::zeros()
        };
        let p_hd = if finite(&p_hd) {
            here + (p_hd - here).map(|e| e.clamp(-10.0, 10.0))
        } else {
            here
        };
        let w = LqtWeights::from_gains(&self.scene.gains, k_h, d_h, p_hd);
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
        let g = &self.scene.gains;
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
        let g = &self.scene.gains;
        // The human's input fades in over `human_input_ramp_s` after the observer has settled,
        // so the virtual object does not ask the team for a step in acceleration.
        let fade = ((t - g.observer_settle_s) / g.human_input_ramp_s.max(1e-9)).clamp(0.0, 1.0);
        -Vec6::from(g.d_v).component_mul(&self.virt.xd) + fade * dead_zone(h, g.k_gamma, g.t_h)
    }
}
