//! The communication graph 𝒢 (Section 2.4): undirected, connected; neighbour sets N_i and the
//! Laplacian L. Robots are 0-based here ([`RobotId`]); scene files are 1-based like the paper.

use nalgebra::DMatrix;

crate::choice! {
    /// The communication graph's shape (`graph.topology`); `star`'s centre is the leader,
    /// `edges` reads `graph.edges`.
    pub enum Topology {
        Line = "line",
        Ring = "ring",
        Star = "star",
        Complete = "complete",
        Edges = "edges",
    }
}

pub use crate::team::RobotId;

#[derive(Clone, Debug)]
pub struct Graph {
    /// Number of robots.
    pub n: usize,
    /// Undirected edges (i < j), 0-based.
    pub edges: Vec<(usize, usize)>,
    /// Neighbour sets N_i, sorted.
    pub neighbours: Vec<Vec<usize>>,
}

impl Graph {
    /// Up to this team size [`Graph::edge_expansion`] enumerates the 2^N subsets.
    pub const EXACT_EXPANSION_MAX_N: usize = 20;

    /// The graph of a topology over `n` robots (`edges`, 1-based, for `Topology::Edges`).
    /// Errors carry (scene key, message).
    pub fn from_spec(
        topology: Topology,
        edges: &[[usize; 2]],
        n: usize,
        leader: usize,
    ) -> Result<Graph, (String, String)> {
        let list: Vec<(usize, usize)> = match topology {
            Topology::Line => (1..n).map(|i| (i - 1, i)).collect(),
            Topology::Ring => (0..n).map(|i| (i, (i + 1) % n)).collect(),
            Topology::Star => (0..n)
                .filter(|&i| i != leader)
                .map(|i| (leader, i))
                .collect(),
            Topology::Complete => (0..n)
                .flat_map(|i| (i + 1..n).map(move |j| (i, j)))
                .collect(),
            Topology::Edges => {
                let mut e = vec![];
                for (k, &[a, b]) in edges.iter().enumerate() {
                    if a < 1 || a > n || b < 1 || b > n {
                        return Err((
                            format!("graph.edges[{k}]"),
                            format!("expected robots between 1 and {n}, found [{a}, {b}]"),
                        ));
                    }
                    if a == b {
                        return Err((format!("graph.edges[{k}]"), format!("self-loop [{a}, {b}]")));
                    }
                    e.push((a - 1, b - 1));
                }
                e
            }
        };
        if topology != Topology::Edges && !edges.is_empty() {
            return Err((
                "graph.edges".into(),
                format!(
                    "edges are only read with topology = \"edges\" (topology is \"{}\")",
                    topology
                ),
            ));
        }
        let g = Graph::new(n, &list);
        if !g.is_connected() {
            return Err((
                "graph".into(),
                format!(
                    "the communication graph must be connected (Section 2.4); components: {:?}",
                    g.components()
                        .iter()
                        .map(|c| c.iter().map(|i| i + 1).collect::<Vec<_>>())
                        .collect::<Vec<_>>()
                ),
            ));
        }
        Ok(g)
    }

    /// Graph from 0-based undirected edges (duplicates merged).
    pub fn new(n: usize, edges: &[(usize, usize)]) -> Graph {
        let mut norm: Vec<(usize, usize)> =
            edges.iter().map(|&(a, b)| (a.min(b), a.max(b))).collect();
        norm.sort_unstable();
        norm.dedup();
        let mut neighbours = vec![vec![]; n];
        for &(a, b) in &norm {
            neighbours[a].push(b);
            neighbours[b].push(a);
        }
        for nb in &mut neighbours {
            nb.sort_unstable();
        }
        Graph {
            n,
            edges: norm,
            neighbours,
        }
    }

    /// Hop distance of every robot from `source` (breadth first; `usize::MAX`: unreachable).
    pub fn hops_from(&self, source: usize) -> Vec<usize> {
        let mut hops = vec![usize::MAX; self.n];
        hops[source] = 0;
        let mut queue = std::collections::VecDeque::from([source]);
        while let Some(i) = queue.pop_front() {
            for &j in &self.neighbours[i] {
                if hops[j] == usize::MAX {
                    hops[j] = hops[i] + 1;
                    queue.push_back(j);
                }
            }
        }
        hops
    }

    /// Connected components (0-based robot lists).
    pub fn components(&self) -> Vec<Vec<usize>> {
        let mut seen = vec![false; self.n];
        let mut out = vec![];
        for s in 0..self.n {
            if seen[s] {
                continue;
            }
            let mut comp = vec![];
            let mut stack = vec![s];
            seen[s] = true;
            while let Some(i) = stack.pop() {
                comp.push(i);
                for &j in &self.neighbours[i] {
                    if !seen[j] {
                        seen[j] = true;
                        stack.push(j);
                    }
                }
            }
            comp.sort_unstable();
            out.push(comp);
        }
        out
    }

    pub fn is_connected(&self) -> bool {
        self.components().len() == 1
    }

    /// Laplacian L = D − A (N × N).
    pub fn laplacian(&self) -> DMatrix<f64> {
        let mut l = DMatrix::zeros(self.n, self.n);
        for &(a, b) in &self.edges {
            l[(a, b)] -= 1.0;
            l[(b, a)] -= 1.0;
            l[(a, a)] += 1.0;
            l[(b, b)] += 1.0;
        }
        l
    }

    /// (λ_min, λ_max) of H = L_followers + diag(b), b_i = 1 for the leader's neighbours: the
    /// matrix of the followers' observer (39).
    pub fn pinned_laplacian_range(&self, leader: usize) -> (f64, f64) {
        let followers: Vec<usize> = (0..self.n).filter(|&i| i != leader).collect();
        let l = self.laplacian();
        let h = DMatrix::from_fn(followers.len(), followers.len(), |a, b| {
            l[(followers[a], followers[b])]
        });
        let ev = h.symmetric_eigenvalues();
        (ev.min(), ev.max())
    }

    /// The edge expansion h(𝒢) = min over robot sets S with |S| ≤ N/2 of |∂S|/|S| (edges
    /// leaving S per robot in S), by enumerating the subsets: `None` above
    /// [`Graph::EXACT_EXPANSION_MAX_N`] robots or for a single robot.
    pub fn edge_expansion(&self) -> Option<f64> {
        let n = self.n;
        if !(2..=Self::EXACT_EXPANSION_MAX_N).contains(&n) {
            return None;
        }
        let adjacency: Vec<u32> = self
            .neighbours
            .iter()
            .map(|nb| nb.iter().fold(0u32, |m, &j| m | (1 << j)))
            .collect();
        let mut best = f64::INFINITY;
        for set in 1u32..(1 << n) {
            let size = set.count_ones() as usize;
            if size > n / 2 {
                continue;
            }
            let cut: u32 = (0..n)
                .filter(|&i| set & (1 << i) != 0)
                .map(|i| (adjacency[i] & !set).count_ones())
                .sum();
            best = best.min(cut as f64 / size as f64);
        }
        Some(best)
    }

    /// The Laplacian's eigenvalues, ascending (λ₁ = 0 ≤ λ₂ ≤ … ≤ λ_max).
    pub fn laplacian_spectrum(&self) -> Vec<f64> {
        let mut ev: Vec<f64> = self
            .laplacian()
            .symmetric_eigenvalues()
            .iter()
            .copied()
            .collect();
        ev.sort_by(f64::total_cmp);
        ev
    }

    /// Algebraic connectivity λ₂(L) (second-smallest Laplacian eigenvalue).
    pub fn algebraic_connectivity(&self) -> f64 {
        self.laplacian_spectrum().get(1).copied().unwrap_or(0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn laplacian_of_a_ring_has_the_closed_form_spectrum() {
        // Ring C_n: eigenvalues 2 − 2 cos(2πk/n); λ₂ = 2 − 2 cos(2π/n).
        for n in [3, 6, 12] {
            let g = Graph::new(n, &(0..n).map(|i| (i, (i + 1) % n)).collect::<Vec<_>>());
            let want = 2.0 - 2.0 * (2.0 * std::f64::consts::PI / n as f64).cos();
            let got = g.algebraic_connectivity();
            println!("ring {n}: λ₂ = {got:.12} (closed form {want:.12})");
            assert!((got - want).abs() < 1e-10);
            let l = g.laplacian();
            assert!((l * nalgebra::DVector::from_element(n, 1.0)).norm() < 1e-14);
        }
    }

    #[test]
    fn disconnected_graph_is_reported_with_its_components() {
        let (key, msg) = Graph::from_spec(Topology::Edges, &[[1, 2], [3, 4]], 4, 0).unwrap_err();
        println!("{key}: {msg}");
        assert_eq!(key, "graph");
        assert!(msg.contains("[[1, 2], [3, 4]]"));
    }
}
