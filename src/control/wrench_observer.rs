//! Distributed human- and internal-wrench estimation, eqs. (28)–(38).
//!
//! Per robot i, from its own grasp wrench h_i, its own view of the object's motion (through its
//! chain, Assumption 1) and the known object model (Assumption 2):
//!
//! * the generalized-momentum residual θ_i (28)–(30), realised at the object's COM
//!   (docs/architecture.md, "Frames and conventions"): m = [m_o v_c; I_w ω], ṁ = Σ h + h_h − g_o, α
//!   = g_o, so θ̇_i = K_θ(Σ_{j≠i} h_j + h_h − θ_i): a first-order filter of the other robots' and
//!   the human's wrench (bandwidth K_θ);
//! * ξ_i = (I − Γ_iG†G_i)h_i − Γ_iG†θ_i = (1 − 1/N)h_i − θ_i/N (33) ≈ h_int,i − h_h/N (34);
//! * the finite-time consensus (35): ż_i = γ Σ_{j∈N_i} sign(^jĥ_h − ^iĥ_h),
//!   ^iĥ_h = z_i − Nξ_i, with z_i(0) = 0 so that on an undirected graph Σ z_i stays 0 and every
//!   ^iĥ_h converges to −Σ_j ξ_j ≈ h_h; then ĥ_int,i = ξ_i + ^iĥ_h/N (36) and the external
//!   contribution h_i − ĥ_int,i (38).
//!
//! Explicit Euler at the tick, as the paper's gains assume. Taken literally at the tick, the
//! sign terms chatter with an amplitude of about γ·dt per neighbour on z_i (0.3 N per
//! component per neighbour with Table 2's γ = 300 at 1 ms), a floor under every estimate's
//! error (`tests/estimation.rs` shows the letter chattering). With `gains.consensus_layer` = c > 0
//! the sign is realised as sat(d/ε) with the boundary layer ε = c·N·γ·dt: outside it the
//! update is the sign's, inside it the pair terms are linear, (1/(cN))·Σ_j(^jĥ_h − ^iĥ_h) per
//! tick, and ε → 0 as dt → 0, the paper's law. A choice the paper leaves open (its discrete
//! realisation of the sign); the scenes derive c from the graph and the delay so that no mode
//! of the delayed linear consensus rings (`control::network`; c = 4 on the paper's line of 3,
//! `tests/network.rs`). The pair terms stay odd, so Σ_i z_i stays 0.
//! The price: inside the layer the disagreement decays by λ₂/(cN) per tick instead of in
//! finite time, fast on dense graphs, slow on long sparse ones (`tests/estimation.rs`
//! measures both ways on lines, rings, stars and complete graphs of 3, 6 and 12), and a
//! moving input is followed with the lag (dt/g)·L⁺·u̇. `gains.consensus_order = 2` runs a
//! second consensus of the same law on the first one's output x₁ (x₂ = z₂ + x₁; Σ z₂ = 0
//! as well), which follows a ramp without lag (docs/method.md measures where it helps).
//! Wrenches are `[f; moment]`, world frame, at Σ_h unless a name says `_com`.

use crate::control::network::HumanWrenchSum;
use crate::control::wrench_tree::{SumTree, WrenchTree};
use crate::math::{Iso3, Vec3, Vec6, stack, transport_wrench};
use crate::team::ObjectModel;
use crate::team::TreeSums;

/// Every robot's wrench observer (keys of `[gains]`; defaults: Table 2): the momentum
/// observer (28) and the human-wrench consensus (35).
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct WrenchObserverGains {
    /// Momentum observer gain K_θ (eq. 28), scalar times I₆ [1/s].
    pub k_theta: f64,
    /// Consensus gain γ (eq. 35). A scene that does not set it gets γ = N·B/h(𝒢) from its
    /// graph (`control::network`; 300 on the paper's line of 3).
    pub gamma: f64,
    /// The discrete-time sign of (35): 0 is the letter, sign(d); c > 0 is sat(d / ε) with the
    /// boundary layer ε = c·N·γ·dt, which tends to the sign as dt → 0 and leaves no chatter at
    /// the tick (module doc). A scene that does not set it gets c from its graph and delay
    /// (`control::network`: no consensus mode rings; 4 on the paper's line of 3).
    pub consensus_layer: f64,
    /// 1: (35) as written, one consensus whose disagreement lags a moving input by
    /// ≈ T·u̇ (T its slowest time constant); 2: a second consensus on the first one's output
    /// (the cascade of discrete dynamic average consensus), which follows a ramp with no lag
    /// and a sinusoid of frequency ω with ≈ (ωT)² of it (module doc).
    pub consensus_order: usize,
    /// How ĥ_h = −Σ_j ξ_j is had: `consensus`, (35); `tree`, the exact sum over the leader's
    /// breadth-first tree (module `wrench_tree`); `auto`, the consensus where its slowest
    /// time constant with fresh messages is within the paper network's and no message is lost,
    /// the tree elsewhere (`control::network`, docs/method.md item 6).
    pub human_wrench_sum: HumanWrenchSum,
}

impl Default for WrenchObserverGains {
    fn default() -> Self {
        WrenchObserverGains {
            k_theta: 800.0,
            gamma: 300.0,
            consensus_layer: 0.0,
            consensus_order: 1,
            human_wrench_sum: HumanWrenchSum::Auto,
        }
    }
}

impl WrenchObserverGains {
    /// Its keys' ranges (`scene::validate` names a refusal `gains.<field>`).
    pub fn check(&self) -> crate::checks::Checked {
        crate::check_fields!(self; positive: [k_theta, gamma])?;
        if !(1..=2).contains(&self.consensus_order) {
            return Err(crate::checks::Refusal::new(
                "consensus_order",
                format!(
                    "expected 1 ((35) as written) or 2 (a second consensus stage), found {}",
                    self.consensus_order
                ),
            ));
        }
        Ok(())
    }
}

/// Component-wise signum with sign(0) = 0 (`f64::signum(0.0)` is 1).
pub fn sign(v: &Vec6) -> Vec6 {
    v.map(|x| {
        if x > 0.0 {
            1.0
        } else if x < 0.0 {
            -1.0
        } else {
            0.0
        }
    })
}

/// The object's state as one robot sees it, at its COM: momentum and gravity term.
#[derive(Clone, Copy, Debug)]
pub struct ObjectMomentum {
    /// [m_o v_c; I_w ω], world [kg·m/s; kg·m²/s].
    pub momentum: Vec6,
    /// g_o = −(gravity wrench) at the COM [N; N·m].
    pub gravity_term: Vec6,
    /// COM and Σ_h positions, world [m].
    pub com: Vec3,
    pub p_h: Vec3,
}

impl ObjectMomentum {
    /// From the pose and twist `[v; ω]` of Σ_h and the object model.
    pub fn from_frame(object: &ObjectModel, gravity: &Vec3, pose_h: &Iso3, twist_h: &Vec6) -> Self {
        let r = pose_h.rotation;
        let p_h = pose_h.translation.vector;
        let com = p_h + r * object.com_in_h;
        let w = twist_h.fixed_rows::<3>(3).into_owned();
        let v_c = twist_h.fixed_rows::<3>(0) + w.cross(&(com - p_h));
        let rm = r.to_rotation_matrix().into_inner();
        let i_w = rm * object.inertia * rm.transpose();
        ObjectMomentum {
            momentum: stack(&(object.mass_kg * v_c), &(i_w * w)),
            gravity_term: stack(&(-object.mass_kg * gravity), &Vec3::zeros()),
            com,
            p_h,
        }
    }
}

/// The momentum residual θ (28) of one robot, at the object's COM.
#[derive(Clone, Debug)]
pub struct MomentumObserver {
    /// K_θ [1/s] (scalar × I₆).
    pub k_theta: f64,
    integral: Vec6,
    initial_momentum: Option<Vec6>,
    /// θ at the COM [N; N·m].
    pub theta_com: Vec6,
}

impl MomentumObserver {
    pub fn new(k_theta: f64) -> Self {
        MomentumObserver {
            k_theta,
            integral: Vec6::zeros(),
            initial_momentum: None,
            theta_com: Vec6::zeros(),
        }
    }

    /// One step of (28): `own_wrench_com` is G_i h_i at the COM over the last step.
    /// θ = K_θ(∫(α − h_i − θ)dτ + m(t) − m(t₀)); θ(t₀) = 0.
    pub fn update(&mut self, dt: f64, state: &ObjectMomentum, own_wrench_com: &Vec6) -> Vec6 {
        let Some(m0) = self.initial_momentum else {
            // First sample: nothing has been integrated yet.
            self.initial_momentum = Some(state.momentum);
            return self.theta_com;
        };
        self.integral += dt * (state.gravity_term - own_wrench_com - self.theta_com);
        self.theta_com = self.k_theta * (self.integral + state.momentum - m0);
        self.theta_com
    }
}

/// The finite-time consensus state z_i of (35).
#[derive(Clone, Debug)]
pub struct HumanWrenchConsensus {
    pub gamma: f64,
    pub team_size: usize,
    /// c of the boundary layer ε = c N γ dt (0: the sign itself).
    pub layer: f64,
    /// z_i [N; N·m].
    pub z: Vec6,
    /// 1 or 2 (`gains.consensus_order`).
    pub order: usize,
    /// The second stage's state z₂,i (order 2) [N; N·m].
    pub z2: Vec6,
}

impl HumanWrenchConsensus {
    pub fn new(gamma: f64, team_size: usize) -> Self {
        HumanWrenchConsensus {
            gamma,
            team_size,
            layer: 0.0,
            z: Vec6::zeros(),
            order: 1,
            z2: Vec6::zeros(),
        }
    }

    /// With `order` stages (1: (35) as written; 2: a second consensus on the first's output).
    pub fn with_order(mut self, order: usize) -> Self {
        self.order = order.clamp(1, 2);
        self
    }

    /// The stages' outputs [x₁, x₂]: x₁ = z_i − N ξ_i, the first consensus's; x₂ = z₂,i + x₁,
    /// the second's, whose input is x₁ (x₂ = x₁ with one stage).
    pub fn stages(&self, xi: &Vec6) -> [Vec6; 2] {
        let x1 = self.estimate_first(xi);
        let x2 = if self.order == 2 { self.z2 + x1 } else { x1 };
        [x1, x2]
    }

    /// The last stage's output: ^iĥ_h.
    pub fn estimate(&self, xi: &Vec6) -> Vec6 {
        self.stages(xi)[1]
    }

    /// With the boundary layer ε = `c`·N·γ·dt on the sign (0: none).
    pub fn with_layer(mut self, c: f64) -> Self {
        self.layer = c;
        self
    }

    /// ^iĥ_h = z_i − N ξ_i of (35), the first stage.
    fn estimate_first(&self, xi: &Vec6) -> Vec6 {
        self.z - self.team_size as f64 * xi
    }

    /// z_i ← z_i + dt γ Σ_j sign(^jĥ_h(τ) − ^iĥ_h(τ)), over pairs (neighbour's value, own
    /// value) taken at the same tick τ; with a boundary layer ε > 0 the sign is sat(·/ε).
    ///
    /// NOTE: comparing values of the same tick makes robot i's and robot j's terms exactly
    /// opposite, so Σ_i z_i stays 0 on an undirected graph even though messages arrive a tick
    /// (or more) late; comparing the neighbour's old value with one's current value does not,
    /// and Σ z_i then drifts, biasing every estimate by the same amount.
    pub fn update(&mut self, dt: f64, pairs: impl IntoIterator<Item = (Vec6, Vec6)>) {
        self.z += self.increment(dt, pairs);
    }

    /// Both stages at once, over pairs (neighbour's stages, own stages) of the same tick.
    pub fn update_stages(&mut self, dt: f64, pairs: &[([Vec6; 2], [Vec6; 2])]) {
        self.z += self.increment(dt, pairs.iter().map(|(j, i)| (j[0], i[0])));
        if self.order == 2 {
            self.z2 += self.increment(dt, pairs.iter().map(|(j, i)| (j[1], i[1])));
        }
    }

    /// dt γ Σ_j sat((x_j − x_i)/ε) (the sign when ε = 0): one stage's step.
    fn increment(&self, dt: f64, pairs: impl IntoIterator<Item = (Vec6, Vec6)>) -> Vec6 {
        let eps = self.layer * self.team_size as f64 * self.gamma * dt;
        let s: Vec6 = if eps > 0.0 {
            pairs
                .into_iter()
                .map(|(hj, hi)| (hj - hi).map(|d| (d / eps).clamp(-1.0, 1.0)))
                .sum()
        } else {
            pairs.into_iter().map(|(hj, hi)| sign(&(hj - hi))).sum()
        };
        dt * self.gamma * s
    }
}

/// What the observer gives robot i at one tick (world, at Σ_h).
#[derive(Clone, Copy, Debug, Default)]
pub struct WrenchEstimates {
    /// θ_i ≈ Σ_{j≠i} h_j + h_h.
    pub theta: Vec6,
    /// ξ_i (33).
    pub xi: Vec6,
    /// ^iĥ_h (35): the last stage's output.
    pub human: Vec6,
    /// The consensus stages' outputs [x₁, x₂] this tick (what the robot sends).
    pub stages: [Vec6; 2],
    /// ĥ_int,i (36).
    pub internal: Vec6,
    /// h_i − ĥ_int,i (38): robot i's estimated contribution to the object's motion.
    pub external: Vec6,
    /// With the tree sum: what this robot sends for it (module `wrench_tree`).
    pub tree: TreeSums,
}

/// Eqs. (28)–(38) for one robot.
#[derive(Clone, Debug)]
pub struct WrenchObserver {
    pub object: ObjectModel,
    pub gravity: Vec3,
    pub momentum: MomentumObserver,
    pub consensus: HumanWrenchConsensus,
    /// `gains.human_wrench_sum = "tree"`: ĥ_h from the tree sum; (35) is then not run.
    pub tree: Option<WrenchTree>,
    pub last: WrenchEstimates,
}

impl WrenchObserver {
    pub fn new(
        object: ObjectModel,
        gravity: Vec3,
        gains: &WrenchObserverGains,
        team_size: usize,
    ) -> Self {
        WrenchObserver {
            object,
            gravity,
            momentum: MomentumObserver::new(gains.k_theta),
            consensus: HumanWrenchConsensus::new(gains.gamma, team_size)
                .with_layer(gains.consensus_layer)
                .with_order(gains.consensus_order),
            tree: None,
            last: WrenchEstimates::default(),
        }
    }

    /// ĥ_h from the tree sum over `tree` instead of (35)'s consensus.
    pub fn with_tree(mut self, tree: SumTree) -> Self {
        self.tree = Some(WrenchTree::new(tree));
        self
    }

    /// Estimates for this tick from the robot's own data; the consensus state then moves on
    /// with the pairs (neighbour's stages, own stages) of the same tick τ from the messages
    /// just received (with the tree sum, the tree's state has heard them already).
    pub fn step(
        &mut self,
        tick: u64,
        dt: f64,
        pose_h: &Iso3,
        twist_h: &Vec6,
        own_wrench: &Vec6,
        pairs: &[([Vec6; 2], [Vec6; 2])],
    ) -> WrenchEstimates {
        let n = self.consensus.team_size as f64;
        let state = ObjectMomentum::from_frame(&self.object, &self.gravity, pose_h, twist_h);
        let own_com = transport_wrench(own_wrench, &state.p_h, &state.com);
        let theta_com = self.momentum.update(dt, &state, &own_com);
        let theta = transport_wrench(&theta_com, &state.com, &state.p_h);
        let xi = (1.0 - 1.0 / n) * own_wrench - theta / n;
        let (stages, human, tree) = match self.tree.as_mut() {
            Some(t) => {
                let sums = t.step(tick, &xi);
                let h = t.human();
                ([h, h], h, sums)
            }
            None => {
                let stages = self.consensus.stages(&xi);
                self.consensus.update_stages(dt, pairs);
                (stages, stages[1], TreeSums::default())
            }
        };
        let internal = xi + human / n;
        self.last = WrenchEstimates {
            theta,
            xi,
            human,
            stages,
            internal,
            external: own_wrench - internal,
            tree,
        };
        self.last
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{Mat3, Quat};

    fn object() -> ObjectModel {
        ObjectModel {
            mass_kg: 5.0,
            inertia: Mat3::from_diagonal(&Vec3::new(1.25, 1.25, 2.5)),
            com_in_h: Vec3::new(0.2, -0.1, 0.0),
        }
    }

    /// A free body under a known constant wrench (plus gravity), integrated exactly: the
    /// residual of an observer that measures nothing (h_i = 0) converges to that wrench as
    /// 1 − e^(−K_θ t).
    #[test]
    fn momentum_residual_of_a_free_body_recovers_the_applied_wrench() {
        let o = object();
        let g = Vec3::new(0.0, 0.0, -9.81);
        let dt = 1e-3;
        let k = 800.0;
        let applied_com = Vec6::new(3.0, -2.0, 60.0, 0.5, -0.3, 0.2); // at the COM, includes support
        let mut obs = MomentumObserver::new(k);
        let (mut v, mut w) = (Vec3::zeros(), Vec3::new(0.1, 0.0, 0.3));
        let mut rot = Quat::identity();
        let mut worst_late: f64 = 0.0;
        for tick in 0..200 {
            let rm = rot.to_rotation_matrix().into_inner();
            let i_w = rm * o.inertia * rm.transpose();
            let state = ObjectMomentum {
                momentum: stack(&(o.mass_kg * v), &(i_w * w)),
                gravity_term: stack(&(-o.mass_kg * g), &Vec3::zeros()),
                com: Vec3::zeros(),
                p_h: Vec3::zeros(),
            };
            let theta = obs.update(dt, &state, &Vec6::zeros());
            let t = tick as f64 * dt;
            // Closed form of the discrete filter: θ_k = (1 − (1 − K dt)^k) · wrench.
            let want = applied_com * (1.0 - (1.0 - k * dt).powi(tick));
            if tick > 0 {
                let e = (theta - want).norm() / applied_com.norm();
                if t > 0.02 {
                    worst_late = worst_late.max((theta - applied_com).norm());
                }
                assert!(e < 1e-3, "tick {tick}: θ {theta:?} vs {want:?}");
            }
            // Exact momentum integration under the applied wrench and gravity.
            let f = applied_com.fixed_rows::<3>(0) + o.mass_kg * g;
            let n_c = applied_com.fixed_rows::<3>(3).into_owned();
            v += dt * f / o.mass_kg;
            let l = i_w * w + dt * n_c; // angular momentum
            rot = Quat::from_scaled_axis(w * dt) * rot;
            let rm = rot.to_rotation_matrix().into_inner();
            w = (rm * o.inertia * rm.transpose()).try_inverse().unwrap() * l;
        }
        println!(
            "momentum residual after 20 ms: |θ − w| ≤ {worst_late:.2e} (|w| = {:.1})",
            applied_com.norm()
        );
        assert!(worst_late < 1e-4 * applied_com.norm());
    }

    /// Ramp inputs on a line of 6 inside the boundary layer, with one-tick-old pairs: one
    /// stage leaves the closed-form lag of linear dynamic consensus, e = (dt/g)·L⁺·u̇ with
    /// g = γ dt/ε (u_i = −Nξ_i), and a second stage removes it; both keep the mean exact.
    #[test]
    fn a_second_consensus_stage_follows_a_ramp_without_lag() {
        let n = 6;
        let graph =
            crate::control::graph::Graph::new(n, &(1..n).map(|i| (i - 1, i)).collect::<Vec<_>>());
        let (gamma, dt, layer) = (300.0, 1e-3, 40.0);
        let slope = 1.0 / (layer * n as f64); // g = γ dt / ε
        // ξ_i(t) = −(a_i t)/N in one component: u_i = a_i t, a ramp per robot [N/s].
        let rate = [3.0, -1.0, 4.0, -2.0, 0.5, -4.5];
        let mean_rate = rate.iter().sum::<f64>() / n as f64;
        let l_pinv = graph.laplacian().pseudo_inverse(1e-12).expect("pinv");
        let u_dot = nalgebra::DVector::from_fn(n, |i, _| rate[i] - mean_rate);
        let lag = (&l_pinv * &u_dot) * (dt / slope);
        for order in [1usize, 2] {
            let mut c: Vec<HumanWrenchConsensus> = (0..n)
                .map(|_| {
                    HumanWrenchConsensus::new(gamma, n)
                        .with_layer(layer)
                        .with_order(order)
                })
                .collect();
            let mut history: Vec<Vec<[Vec6; 2]>> = vec![];
            let mut worst_mean: f64 = 0.0;
            let mut last = vec![Vec6::zeros(); n];
            // 12 s: 13 time constants of the slowest mode (g λ₂ = 1.1e-3 per tick).
            for tick in 0..12_000u64 {
                let t = tick as f64 * dt;
                let xi: Vec<Vec6> = (0..n)
                    .map(|i| Vec6::new(-rate[i] * t / n as f64, 0.0, 0.0, 0.0, 0.0, 0.0))
                    .collect();
                let stages: Vec<[Vec6; 2]> = (0..n).map(|i| c[i].stages(&xi[i])).collect();
                let est: Vec<Vec6> = (0..n).map(|i| c[i].estimate(&xi[i])).collect();
                let mean = mean_rate * t;
                worst_mean =
                    worst_mean.max((est.iter().map(|e| e[0]).sum::<f64>() / n as f64 - mean).abs());
                last = est
                    .iter()
                    .map(|e| e - Vec6::new(mean, 0.0, 0.0, 0.0, 0.0, 0.0))
                    .collect();
                history.push(stages);
                // Pairs of the tick before (the messages' one-tick delay), like with like.
                if tick >= 1 {
                    let old = &history[tick as usize - 1];
                    for i in 0..n {
                        let pairs: Vec<([Vec6; 2], [Vec6; 2])> = graph.neighbours[i]
                            .iter()
                            .map(|&j| (old[j], old[i]))
                            .collect();
                        c[i].update_stages(dt, &pairs);
                    }
                }
            }
            let err = (0..n)
                .map(|i| (last[i][0] - if order == 1 { lag[i] } else { 0.0 }).abs())
                .fold(0.0, f64::max);
            println!(
                "order {order}: disagreement {:?} N; against {} {err:.2e} N; mean off by {worst_mean:.1e} N",
                last.iter()
                    .map(|e| format!("{:.4}", e[0]))
                    .collect::<Vec<_>>(),
                if order == 1 { "(dt/g) L⁺ u̇" } else { "0" },
            );
            let scale = lag.amax();
            assert!(
                err < 1e-3 * scale,
                "order {order}: {err} against the lag {scale}"
            );
            assert!(worst_mean < 1e-9);
        }
    }

    /// Consensus with constant inputs on a fixed graph: every estimate reaches the mean of
    /// −Nξ_i in finite time and then stays within the chattering band γ·dt·degree.
    #[test]
    fn consensus_with_constant_inputs_converges_to_the_mean() {
        let n = 5;
        let edges = [(0, 1), (1, 2), (2, 3), (3, 4)];
        let nb: Vec<Vec<usize>> = (0..n)
            .map(|i| {
                edges
                    .iter()
                    .filter_map(|&(a, b)| {
                        if a == i {
                            Some(b)
                        } else if b == i {
                            Some(a)
                        } else {
                            None
                        }
                    })
                    .collect()
            })
            .collect();
        let xi: Vec<Vec6> = (0..n)
            .map(|i| Vec6::from_fn(|r, _| ((i * 7 + r * 3) % 5) as f64 - 2.0))
            .collect();
        let mean: Vec6 = xi.iter().map(|x| -(n as f64) * x).sum::<Vec6>() / n as f64;
        let (gamma, dt) = (300.0, 1e-3);
        let mut c: Vec<HumanWrenchConsensus> = (0..n)
            .map(|_| HumanWrenchConsensus::new(gamma, n))
            .collect();
        let mut settle = None;
        for tick in 0..2000 {
            let est: Vec<Vec6> = (0..n).map(|i| c[i].estimate(&xi[i])).collect();
            let err = est.iter().map(|e| (e - mean).amax()).fold(0.0, f64::max);
            if err < 2.0 * gamma * dt * 2.0 && settle.is_none() {
                settle = Some(tick);
            } else if err >= 2.0 * gamma * dt * 2.0 {
                settle = None;
            }
            for i in 0..n {
                let own = est[i];
                c[i].update(dt, nb[i].iter().map(|&j| (est[j], own)));
            }
        }
        let sum_z: Vec6 = c.iter().map(|c| c.z).sum();
        println!(
            "consensus on a line of {n}: settled at tick {settle:?} into ±{:.2}; |Σ z| = {:.1e}",
            4.0 * gamma * dt,
            sum_z.norm()
        );
        assert!(settle.is_some_and(|t| t < 1000));
        assert!(sum_z.norm() < 1e-9);
    }
}
