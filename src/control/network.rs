//! What must follow the network: the consensus (35)'s gain and boundary layer, the leader's
//! settle time before it trusts ^lĥ_h, and the admittance's low-pass, computed from N, the
//! graph and the delay (docs/method.md, "What follows the network"). Each is anchored so that
//! the paper's network — the line of 3 with fresh messages — gets exactly the paper scene's
//! γ = 300, 50 ms and 0.2 s (and c = 4, where the paper scene had 2: see the second item); a
//! scene key still overrides any of them.
//!
//! * **γ, from the cut condition.** ^iĥ_h = z_i + u_i with u_i = −Nξ_i. For every robot to agree
//!   while the u_i move, the sign terms must carry, across every cut (S, S̄) of the graph, the
//!   drift Σ_{i∈S}(u̇_i − ū̇), at most γ per cut edge (max-flow/min-cut). With |u̇_i − ū̇| ≤ N·B
//!   (B: how fast one robot's internal wrench may move) that is γ ≥ N·B / h(𝒢), h the edge
//!   expansion min_{|S| ≤ N/2} |∂S|/|S|. h is computed exactly up to
//!   [`Graph::EXACT_EXPANSION_MAX_N`] robots and bounded below by Cheeger's λ₂/2 beyond.
//! * **The boundary layer, from the delay.** Inside ε the pair terms are linear with slope
//!   g = γ·dt/ε per tick, against values D = delay + 1 ticks old: x ← x − gL x(k − D), per
//!   Laplacian mode λ the roots of z^{D+1} − z^D + gλ. They are stable for
//!   gλ < 2 sin(π / (2(2D + 1))), but the dominant pair is complex, so the mode rings, above
//!   gλ = D^D / (D + 1)^{D+1} (¼ for D = 1), where two real roots meet. g puts λ_max there: the
//!   fastest consensus none of whose modes rings. The scene key is c = ε/(N γ dt) = 1/(N g).
//! * **The settle time and the admittance's low-pass, from the slowest mode.** Inside the layer
//!   the disagreement decays with the time constant T = dt/(g λ₂). The paper's line of 3 has
//!   T = 12 ms, a settle time of 50 ms and a low-pass of 0.2 s: both keep those multiples of
//!   T, never below the paper's values. The low-pass breaks the loop ^lĥ_h →
//!   admittance → motion → internal wrench → N·h_int in u_i → the consensus's lag → ^lĥ_h,
//!   whose lag grows with T.
//! * **The relay's horizon**: the leader's eccentricity times D ticks (`setup::belief`).
//! * **How ĥ_h is summed** (`gains.human_wrench_sum`, module `wrench_tree`): where T with
//!   fresh messages exceeds the paper network's 12 ticks (a property of the graph: sparse
//!   graphs beyond the line of 3, not delays), or where messages are lost (each lost message breaks the
//!   consensus's Σ_i z_i = 0, and the estimates drift), the exact sum over the leader's tree
//!   replaces (35)'s consensus. Its estimate has no slow mode, only an age of H·D ticks at the leader (H its
//!   eccentricity): the settle time is then the paper's 50 ms plus that age, and the
//!   low-pass the paper's 0.2 s.

use super::graph::Graph;

/// How fast one robot's internal wrench may move for the consensus to follow it [N/s]: the
/// paper's γ = 300 on the line of 3 (h = 1) is N·B/h with B = 100.
pub const INTERNAL_WRENCH_RATE_N_PER_S: f64 = 100.0;
/// The paper's settle time and admittance low-pass [s], the floors of the derived ones.
pub const PAPER_SETTLE_S: f64 = 0.05;
pub const PAPER_ADMITTANCE_FILTER_S: f64 = 0.2;
/// The consensus's slowest time constant on the paper's network, T = dt/(g λ₂) = 12 dt.
pub const PAPER_TIME_CONSTANT_TICKS: f64 = 12.0;

crate::choice! {
    /// How each robot gets ĥ_h = −Σ_j ξ_j (`gains.human_wrench_sum`).
    pub enum HumanWrenchSum {
        /// `consensus` where its slowest time constant with fresh messages is within the
        /// paper's network's (`PAPER_TIME_CONSTANT_TICKS`, 12 ticks: the paper's line of 3,
        /// complete graphs) and no message is lost, `tree` elsewhere.
        Auto = "auto",
        /// (35): the finite-time consensus, realised with the boundary layer.
        Consensus = "consensus",
        /// The exact sum over the leader's breadth-first tree, H·D ticks old at the leader.
        Tree = "tree",
    }
}

impl HumanWrenchSum {
    /// `auto` resolved for a consensus whose slowest time constant is `t_ticks`, on a network
    /// that loses messages or not.
    pub fn resolve(self, t_ticks: f64, lossy: bool) -> HumanWrenchSum {
        let slow = t_ticks > PAPER_TIME_CONSTANT_TICKS + 1e-9;
        match self {
            HumanWrenchSum::Auto if slow || lossy => HumanWrenchSum::Tree,
            HumanWrenchSum::Auto => HumanWrenchSum::Consensus,
            other => other,
        }
    }
}

/// The graph's figures the derived gains use.
#[derive(Clone, Debug, PartialEq)]
pub struct NetworkFigures {
    pub n: usize,
    /// λ₂(L), the algebraic connectivity.
    pub lambda_2: f64,
    /// λ_max(L).
    pub lambda_max: f64,
    /// h(𝒢) = min_{|S| ≤ N/2} |∂S|/|S| (or its lower bound λ₂/2, see `expansion_exact`).
    pub edge_expansion: f64,
    pub expansion_exact: bool,
    /// The longest shortest path, in hops.
    pub diameter: usize,
    /// The leader's farthest robot, in hops.
    pub leader_eccentricity: usize,
    /// Ticks between a message's sending and its first use: delay_ticks + 1.
    pub message_age_ticks: usize,
    /// The probability that a message is lost (`graph.loss_probability`).
    pub loss_probability: f64,
}

impl NetworkFigures {
    pub fn of(graph: &Graph, leader: usize, delay_ticks: usize) -> NetworkFigures {
        let ev = graph.laplacian_spectrum();
        let lambda_2 = ev.get(1).copied().unwrap_or(0.0);
        let lambda_max = ev.last().copied().unwrap_or(0.0);
        let (edge_expansion, expansion_exact) = match graph.edge_expansion() {
            Some(h) => (h, true),
            None => (lambda_2 / 2.0, false),
        };
        let eccentricity = |v: usize| graph.hops_from(v).into_iter().max().unwrap_or(0);
        NetworkFigures {
            n: graph.n,
            lambda_2,
            lambda_max,
            edge_expansion,
            expansion_exact,
            diameter: (0..graph.n).map(eccentricity).max().unwrap_or(0),
            leader_eccentricity: eccentricity(leader),
            message_age_ticks: delay_ticks + 1,
            loss_probability: 0.0,
        }
    }

    /// With messages lost with probability `p`.
    pub fn with_loss(mut self, p: f64) -> NetworkFigures {
        self.loss_probability = p;
        self
    }
}

/// The relay's horizon [ticks]: the leader's eccentricity (hops) times the ticks each hop
/// takes, so that every robot tracks the same leader tick.
pub fn relay_horizon_ticks(leader_eccentricity: usize, message_age_ticks: usize) -> usize {
    leader_eccentricity * message_age_ticks
}

/// D^D / (D + 1)^{D+1}: the largest g·λ for which the dominant root of z^{D+1} − z^D + gλ is
/// real (the mode decays without ringing; its two largest real roots meet at D/(D + 1));
/// ¼ for D = 1.
pub fn delayed_consensus_critical(age_ticks: usize) -> f64 {
    let d = age_ticks.max(1) as f64;
    (d / (d + 1.0)).powf(d) / (d + 1.0)
}

/// `x` to 4 significant figures: the derived gains are printed and compared as a user would
/// type them (and the paper's network gets its round values exactly).
fn round4(x: f64) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return x;
    }
    let scale = 10f64.powi(3 - x.abs().log10().floor() as i32);
    (x * scale).round() / scale
}

/// The gains that follow the network (module doc), each as the scene key takes it.
#[derive(Clone, Debug, PartialEq)]
pub struct NetworkGains {
    /// `gains.gamma`: γ of (35).
    pub gamma: f64,
    /// `gains.consensus_layer`: c of ε = c N γ dt.
    pub consensus_layer: f64,
    /// `gains.observer_settle_s` [s].
    pub observer_settle_s: f64,
    /// `gains.admittance_filter_s` [s].
    pub admittance_filter_s: f64,
    /// g, the pair terms' slope per tick inside the layer.
    pub consensus_slope: f64,
    /// T = dt/(g λ₂), the consensus's slowest time constant [s].
    pub consensus_time_constant_s: f64,
    /// The relay's horizon: leader eccentricity × message age [ticks].
    pub relay_horizon_ticks: usize,
    /// How ĥ_h is summed (`gains.human_wrench_sum`, never `auto` here).
    pub human_wrench_sum: HumanWrenchSum,
}

impl NetworkGains {
    /// The gains for `f`, ĥ_h summed as `sum` says (`auto` resolved here).
    pub fn derive(f: &NetworkFigures, dt_s: f64, sum: HumanWrenchSum) -> NetworkGains {
        let n = f.n as f64;
        let gamma = n * INTERNAL_WRENCH_RATE_N_PER_S / f.edge_expansion.max(1e-12);
        let slope = delayed_consensus_critical(f.message_age_ticks) / f.lambda_max.max(1e-12);
        let t = dt_s / (slope * f.lambda_2.max(1e-12));
        let horizon = relay_horizon_ticks(f.leader_eccentricity, f.message_age_ticks);
        // The choice follows the graph (its consensus with fresh messages) and the loss, not the
        // delay: on the line of 3 the consensus meets the figures with delays
        // (`tests/network.rs`, `delays_of_one_to_five_ticks_meet_the_figures`).
        let fresh =
            1.0 / (delayed_consensus_critical(1) / f.lambda_max.max(1e-12) * f.lambda_2.max(1e-12));
        let sum = sum.resolve(fresh, f.loss_probability > 0.0);
        let (settle, filter) = match sum {
            HumanWrenchSum::Tree => (
                PAPER_SETTLE_S + horizon as f64 * dt_s,
                PAPER_ADMITTANCE_FILTER_S,
            ),
            _ => {
                let multiples = (t / (PAPER_TIME_CONSTANT_TICKS * dt_s)).max(1.0);
                (
                    PAPER_SETTLE_S * multiples,
                    PAPER_ADMITTANCE_FILTER_S * multiples,
                )
            }
        };
        NetworkGains {
            gamma: round4(gamma),
            consensus_layer: round4(1.0 / (n * slope)),
            observer_settle_s: round4(settle),
            admittance_filter_s: round4(filter),
            consensus_slope: slope,
            consensus_time_constant_s: t,
            relay_horizon_ticks: horizon,
            human_wrench_sum: sum,
        }
    }

    /// The scene keys these set, with their values.
    pub fn keys(&self) -> [(&'static str, f64); 4] {
        [
            ("gamma", self.gamma),
            ("consensus_layer", self.consensus_layer),
            ("observer_settle_s", self.observer_settle_s),
            ("admittance_filter_s", self.admittance_filter_s),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::graph::Topology;

    /// 2 sin(π / (2(2D + 1))): the largest g·λ for which x ← x − gλ x(k − D) is stable
    /// (1 for D = 1).
    pub fn delayed_consensus_bound(age_ticks: usize) -> f64 {
        if age_ticks <= 1 {
            return 1.0; // exactly: z² − z + gλ = 0 has its roots inside the unit circle iff gλ < 1
        }
        2.0 * (std::f64::consts::PI / (2.0 * (2 * age_ticks + 1) as f64)).sin()
    }

    fn graph(t: Topology, n: usize) -> Graph {
        Graph::from_spec(t, &[], n, 0).unwrap()
    }

    /// The paper's network gets the paper scene's values exactly.
    #[test]
    fn the_line_of_three_gets_the_paper_values() {
        let f = NetworkFigures::of(&graph(Topology::Line, 3), 0, 0);
        let g = NetworkGains::derive(&f, 1e-3, HumanWrenchSum::Consensus);
        println!("{f:?}\n{g:?}");
        assert_eq!(
            g.keys().map(|(_, v)| v),
            [300.0, 4.0, 0.05, 0.2],
            "γ, c, settle, low-pass"
        );
        assert_eq!(
            (f.diameter, f.leader_eccentricity, g.relay_horizon_ticks),
            (2, 2, 2)
        );
    }

    /// The delay bounds against the root locus they summarise: x(k+1) = x(k) − a x(k − D) is
    /// stable just below the bound and unstable just above (the roots of
    /// z^{D+1} − z^D + a, by the companion matrix's spectral radius).
    #[test]
    fn the_delay_bound_is_the_edge_of_stability() {
        for d in 1..=6usize {
            let radius = |a: f64| {
                let m = d + 1; // z^{m} = z^{m−1} − a
                let mut c = nalgebra::DMatrix::<f64>::zeros(m, m);
                c[(0, 0)] = 1.0;
                c[(0, m - 1)] = -a;
                for i in 1..m {
                    c[(i, i - 1)] = 1.0;
                }
                c.complex_eigenvalues()
                    .iter()
                    .map(|z| z.norm())
                    .fold(0.0, f64::max)
            };
            let b = delayed_consensus_bound(d);
            let (below, above) = (radius(0.99 * b), radius(1.01 * b));
            println!("D = {d}: bound {b:.4}; radius {below:.5} at 0.99×, {above:.5} at 1.01×");
            assert!(below < 1.0 && above > 1.0);
            // At the critical gain the two largest real roots meet: below it the dominant
            // root is real, above it the dominant pair is complex (the mode rings).
            let complex = |a: f64| {
                let m = d + 1;
                let mut c = nalgebra::DMatrix::<f64>::zeros(m, m);
                c[(0, 0)] = 1.0;
                c[(0, m - 1)] = -a;
                for i in 1..m {
                    c[(i, i - 1)] = 1.0;
                }
                let roots = c.complex_eigenvalues();
                let top = roots.iter().map(|z| z.norm()).fold(0.0, f64::max);
                roots
                    .iter()
                    .any(|z| z.norm() > top - 1e-9 && z.im.abs() > 1e-9)
            };
            let k = delayed_consensus_critical(d);
            println!("D = {d}: critical {k:.5}");
            assert!(!complex(0.98 * k) && complex(1.02 * k) && k < b);
        }
    }

    /// The edge expansion against its closed forms: a line 1/⌊N/2⌋, a ring 2/⌊N/2⌋, a star 1,
    /// the complete graph ⌈N/2⌉; and Cheeger's λ₂/2 ≤ h beyond the exact range.
    #[test]
    fn edge_expansion_has_the_closed_forms() {
        for n in [2usize, 3, 4, 5, 8, 12] {
            let half = (n / 2) as f64;
            for (t, want) in [
                (Topology::Line, 1.0 / half),
                (Topology::Ring, if n > 2 { 2.0 / half } else { 1.0 }),
                (Topology::Star, 1.0),
                (Topology::Complete, n.div_ceil(2) as f64),
            ] {
                let f = NetworkFigures::of(&graph(t, n), 0, 0);
                println!(
                    "{t} {n}: h = {:.4} (closed form {want:.4}), λ₂/2 = {:.4}",
                    f.edge_expansion,
                    f.lambda_2 / 2.0
                );
                assert!(f.expansion_exact && (f.edge_expansion - want).abs() < 1e-12);
                assert!(f.lambda_2 / 2.0 <= f.edge_expansion + 1e-12);
            }
        }
        let big = NetworkFigures::of(&graph(Topology::Line, 24), 0, 0);
        assert!(!big.expansion_exact && big.edge_expansion <= 1.0 / 12.0);
    }

    /// Longer lines and delays get a larger γ and slower settle and low-pass, never below the
    /// paper's; the derived slope keeps every mode of the delayed consensus inside its bound.
    #[test]
    fn sparser_graphs_and_delays_slow_the_leader_down() {
        let line = |n, d| {
            NetworkGains::derive(
                &NetworkFigures::of(&graph(Topology::Line, n), 0, d),
                1e-3,
                HumanWrenchSum::Consensus,
            )
        };
        let (l3, l8, l3d2) = (line(3, 0), line(8, 0), line(3, 2));
        println!("{l3:?}\n{l8:?}\n{l3d2:?}");
        assert!(l8.gamma > l3.gamma && l8.observer_settle_s > l3.observer_settle_s);
        assert!(l3d2.consensus_layer > l3.consensus_layer && l3d2.admittance_filter_s > 0.2);
        let c = NetworkGains::derive(
            &NetworkFigures::of(&graph(Topology::Complete, 12), 0, 0),
            1e-3,
            HumanWrenchSum::Auto,
        );
        assert_eq!((c.observer_settle_s, c.admittance_filter_s), (0.05, 0.2));
        assert_eq!(c.human_wrench_sum, HumanWrenchSum::Consensus);
        // `auto` sums over the tree where T exceeds the paper's 12 ticks: the line of 8
        // (T = 101 ms) then settles after the paper's 50 ms plus the leader's 7-tick age.
        let tree = NetworkGains::derive(
            &NetworkFigures::of(&graph(Topology::Line, 8), 0, 0),
            1e-3,
            HumanWrenchSum::Auto,
        );
        assert_eq!(tree.human_wrench_sum, HumanWrenchSum::Tree);
        assert_eq!(
            (tree.observer_settle_s, tree.admittance_filter_s),
            (0.057, 0.2)
        );
        assert_eq!(l8.relay_horizon_ticks, 7);
        assert_eq!(l3d2.relay_horizon_ticks, 6);
    }
}
