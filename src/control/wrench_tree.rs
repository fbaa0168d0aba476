//! The human wrench as an exact, synchronised sum over a spanning tree of the graph
//! (`gains.human_wrench_sum = "tree"`), in place of (35)'s consensus where that is slow.
//!
//! (35) drives every ^iĥ_h to −Σ_j ξ_j (module `wrench_observer`). Realised at the tick, its
//! slowest mode decays with the time constant T = dt/(g λ₂), which grows as N² on a line
//! (docs/method.md, "What follows the network"); the leader must wait for
//! it before it trusts ^lĥ_h, and t_c grows with it. The same sum can be had exactly, in a
//! bounded number of ticks, by a convergecast on the breadth-first tree rooted at the leader
//! (height H, the leader's eccentricity; messages D ticks old). Robot i at depth d_i sends
//!
//!   S_i(t) = ξ_i(t − (H − d_i) D) + Σ_{children c} S_c(t − D).
//!
//! Every term of S_i(t) is a ξ of the same tick t − (H − d_i) D (a child at depth d_i + 1
//! sent its own of tick (t − D) − (H − d_i − 1) D), so the leader has S(t) = Σ_j ξ_j(t − H D):
//! the exact sum, H·D ticks old, and ^lĥ_h = −S. The leader sends it down the tree; each robot
//! passes on the freshest total it has, with the tick it is valid at, so robot i has it
//! d_i·D ticks later. Nothing integrates the messages: a lost message costs a tick's partial
//! (the last one heard stands in), never a drift. Messages travel only along graph edges.
//!
//! The total is (H + d_i)·D ticks old where robot i uses it, and the human's force moves, so
//! each robot carries it forward to its own tick with the totals' rate over the last
//! [`RATE_WINDOW_TICKS`] ticks: a first-order hold, as the relay carries χ_v forward
//! (docs/method.md, "What follows the network", item 6, has what it removes).

use std::collections::VecDeque;

use crate::control::graph::Graph;
use crate::math::Vec6;
use crate::team::{RobotId, TreeSums};

/// The totals' rate is their change over this many ticks (or the longest span there is).
pub const RATE_WINDOW_TICKS: u64 = 10;

/// Robot k's place in the leader's breadth-first tree.
#[derive(Clone, Debug, PartialEq)]
pub struct SumTree {
    /// The neighbour one hop closer to the leader (the smallest such index); `None` for the
    /// leader.
    pub parent: Option<RobotId>,
    /// The neighbours whose parent this robot is.
    pub children: Vec<RobotId>,
    /// Hops from the leader.
    pub depth: u64,
    /// The tree's height H: the leader's eccentricity [hops].
    pub height: u64,
    /// D: ticks between sending and reading a message (delay + 1).
    pub message_age_ticks: u64,
}

impl SumTree {
    /// Robot `k`'s place in the breadth-first tree of `graph` rooted at `leader` (connected).
    pub fn of(graph: &Graph, leader: usize, k: usize, message_age_ticks: u64) -> SumTree {
        let hops = graph.hops_from(leader);
        let parent_of = |i: usize| {
            (i != leader)
                .then(|| {
                    graph.neighbours[i]
                        .iter()
                        .copied()
                        .find(|&j| hops[j] + 1 == hops[i])
                })
                .flatten()
        };
        SumTree {
            parent: parent_of(k).map(RobotId),
            children: graph.neighbours[k]
                .iter()
                .copied()
                .filter(|&j| parent_of(j) == Some(k))
                .map(RobotId)
                .collect(),
            depth: hops[k] as u64,
            height: hops
                .iter()
                .copied()
                .filter(|&h| h != usize::MAX)
                .max()
                .unwrap_or(0) as u64,
            message_age_ticks,
        }
    }

    /// (H − d)·D: how old the ξ this robot adds to its partial sum is [ticks].
    pub fn own_lag_ticks(&self) -> u64 {
        (self.height - self.depth) * self.message_age_ticks
    }
}

/// One robot's part of the tree sum.
#[derive(Clone, Debug)]
pub struct WrenchTree {
    pub tree: SumTree,
    /// Own ξ by tick, newest last: the last (H − d)·D + 1 of them.
    own: VecDeque<(u64, Vec6)>,
    /// The latest partial sum heard from each child (index into `tree.children`).
    partials: Vec<Option<(u64, Vec6)>>,
    /// The freshest total: (tick, ĥ_h).
    total: Option<(u64, Vec6)>,
    /// The totals received (or, at the leader, made), by tick, newest last: for their rate.
    totals: VecDeque<(u64, Vec6)>,
    /// ĥ_h carried forward to the last step's tick.
    human: Vec6,
}

impl WrenchTree {
    pub fn new(tree: SumTree) -> WrenchTree {
        let lag = tree.own_lag_ticks() as usize;
        WrenchTree {
            own: VecDeque::with_capacity(lag + 1),
            partials: vec![None; tree.children.len()],
            total: None,
            totals: VecDeque::with_capacity(RATE_WINDOW_TICKS as usize + 1),
            human: Vec6::zeros(),
            tree,
        }
    }

    /// What a neighbour sent: a child's partial sum, the parent's total.
    pub fn hear(&mut self, from: RobotId, sums: &TreeSums) {
        if let (Some(k), Some(p)) = (
            self.tree.children.iter().position(|&c| c == from),
            sums.partial,
        ) && self.partials[k].is_none_or(|(t, _)| p.0 > t)
        {
            self.partials[k] = Some(p);
        }
        if self.tree.parent == Some(from)
            && let Some(t) = sums.total
            && self.total.is_none_or(|(have, _)| t.0 > have)
        {
            self.total = Some(t);
        }
    }

    /// This tick's ξ_i in; what to send out. The leader's total is its own sum.
    pub fn step(&mut self, tick: u64, xi: &Vec6) -> TreeSums {
        let lag = self.tree.own_lag_ticks();
        if self.own.len() > lag as usize {
            self.own.pop_front();
        }
        self.own.push_back((tick, *xi));
        // ξ of tick − lag (before the run has that many ticks, the oldest there is).
        let base = tick.saturating_sub(lag);
        let (base, own) = self
            .own
            .iter()
            .find(|(t, _)| *t == base)
            .copied()
            .unwrap_or(self.own[0]);
        // A lost message leaves a child's last partial (an older tick) standing in.
        let sum = self
            .partials
            .iter()
            .flatten()
            .fold(own, |acc, (_, s)| acc + s);
        if self.tree.parent.is_none() {
            self.total = Some((base, -sum));
        }
        self.carry_forward(tick);
        TreeSums {
            partial: Some((base, sum)),
            total: self.total,
        }
    }

    /// ĥ_h at the last step's tick: the freshest total carried forward by its age with the
    /// totals' rate (zero before the first arrives).
    pub fn human(&self) -> Vec6 {
        self.human
    }

    /// Records the freshest total (if new) and carries it forward to `tick`.
    fn carry_forward(&mut self, tick: u64) {
        let Some((at, total)) = self.total else {
            return;
        };
        if self.totals.back().is_none_or(|(t, _)| at > *t) {
            if self.totals.len() > RATE_WINDOW_TICKS as usize {
                self.totals.pop_front();
            }
            self.totals.push_back((at, total));
        }
        // The rate over the widest span within the window (none from a single total).
        let oldest = self
            .totals
            .iter()
            .find(|(t, _)| at - t <= RATE_WINDOW_TICKS)
            .copied()
            .unwrap_or((at, total));
        let rate = if at > oldest.0 {
            (total - oldest.1) / (at - oldest.0) as f64
        } else {
            Vec6::zeros()
        };
        self.human = total + rate * tick.saturating_sub(at) as f64;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::graph::Topology;

    /// ξ_j(t) of a robot: smooth, different per robot.
    fn xi(j: usize, t: u64) -> Vec6 {
        let s = t as f64 * 1e-3;
        Vec6::from_fn(|r, _| ((j + 1) as f64) * (s * (r + 1) as f64 + j as f64).sin() + r as f64)
    }

    /// ξ_j(t) linear in time.
    fn xi_linear(j: usize, t: u64) -> Vec6 {
        let s = t as f64 * 1e-3;
        Vec6::from_fn(|r, _| (j + 1) as f64 * (r as f64 - 2.5) * s + (j * r) as f64)
    }

    /// Runs the tree sum on `graph` with messages `age` ticks old, dropping each message with
    /// `drop(tick, from)`; returns every robot's ĥ_h by tick.
    fn run(
        graph: &Graph,
        leader: usize,
        age: u64,
        ticks: u64,
        xi: impl Fn(usize, u64) -> Vec6,
        drop: impl Fn(u64, usize) -> bool,
    ) -> Vec<Vec<Vec6>> {
        let n = graph.n;
        let mut robots: Vec<WrenchTree> = (0..n)
            .map(|k| WrenchTree::new(SumTree::of(graph, leader, k, age)))
            .collect();
        let mut sent: VecDeque<Vec<TreeSums>> = VecDeque::new();
        let mut out = vec![vec![]; n];
        for t in 0..ticks {
            // Messages sent at t − age arrive now.
            if sent.len() as u64 == age {
                let arriving = sent.pop_front().unwrap();
                for (k, r) in robots.iter_mut().enumerate() {
                    for &j in &graph.neighbours[k] {
                        if !drop(t - age, j) {
                            r.hear(RobotId(j), &arriving[j]);
                        }
                    }
                }
            }
            let msgs: Vec<TreeSums> = robots
                .iter_mut()
                .enumerate()
                .map(|(k, r)| r.step(t, &xi(k, t)))
                .collect();
            for (k, r) in robots.iter().enumerate() {
                out[k].push(r.human());
            }
            sent.push_back(msgs);
        }
        out
    }

    /// With ξ's linear in time (the first-order hold is then exact), every robot's ĥ_h is
    /// −Σ_j ξ_j(t) of its own tick once the totals span the rate window, on lines, rings,
    /// stars and complete graphs, with 1–3 ticks of message age: the leader's sum is the exact
    /// sum of one tick, and the carry-forward the exact continuation. The closed form is the
    /// sum itself, computed directly.
    #[test]
    fn the_leaders_sum_is_the_exact_sum_of_one_tick() {
        for (t, n) in [
            (Topology::Line, 7),
            (Topology::Ring, 8),
            (Topology::Star, 6),
            (Topology::Complete, 5),
        ] {
            let graph = Graph::from_spec(t, &[], n, 0).unwrap();
            for age in 1..=3u64 {
                let h = run(&graph, 0, age, 200, xi_linear, |_, _| false);
                let hops = graph.hops_from(0);
                let height = *hops.iter().max().unwrap() as u64;
                let mut worst = 0.0f64;
                for k in 0..n {
                    let lag = (height + hops[k] as u64) * age;
                    for tick in lag + age + RATE_WINDOW_TICKS..200 {
                        let exact: Vec6 = -(0..n).map(|j| xi_linear(j, tick)).sum::<Vec6>();
                        worst = worst.max((h[k][tick as usize] - exact).abs().max());
                    }
                }
                println!("{t} N = {n}, D = {age}: worst |ĥ_h − (−Σξ(t))| = {worst:.1e}");
                assert!(worst < 1e-10, "{t} {n} {age}");
            }
        }
    }

    /// With 30 % of the messages lost the sums stay within the ξ's change over a few ticks
    /// (no state integrates them, so nothing drifts): bounded by the largest |ξ(t) − ξ(t − 20)|
    /// summed over the team, and the error at the end is no larger than midway.
    #[test]
    fn lost_messages_cost_staleness_not_drift() {
        let graph = Graph::from_spec(Topology::Line, &[], 5, 0).unwrap();
        let lossy = |t: u64, j: usize| (t * 7919 + j as u64 * 104729) % 10 < 3;
        let h = run(&graph, 0, 1, 4000, xi, lossy);
        let err = |tick: u64| {
            let exact: Vec6 = -(0..5).map(|j| xi(j, tick)).sum::<Vec6>();
            (h[0][tick as usize] - exact).abs().max()
        };
        let band: f64 = (0..5)
            .map(|j| (xi(j, 2000) - xi(j, 1980)).abs().max())
            .sum();
        let mid = (1000..2000).map(err).fold(0.0, f64::max);
        let end = (3000..4000).map(err).fold(0.0, f64::max);
        println!("30 % loss: worst error {mid:.3e} (1–2 s), {end:.3e} (3–4 s); band {band:.3e}");
        assert!(mid < band && end < band);
        assert!(end < 2.0 * mid);
    }

    #[test]
    fn the_tree_is_breadth_first_from_the_leader() {
        let graph = Graph::from_spec(Topology::Line, &[], 5, 2).unwrap();
        let t = SumTree::of(&graph, 2, 0, 1);
        assert_eq!((t.parent, t.depth, t.height), (Some(RobotId(1)), 2, 2));
        let root = SumTree::of(&graph, 2, 2, 1);
        assert_eq!(root.parent, None);
        assert_eq!(root.children, vec![RobotId(1), RobotId(3)]);
    }
}
