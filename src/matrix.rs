//! `comanip matrix`: a scene over team sizes × graph families × seeds, in parallel on all
//! cores, judged against the figures a team of any size on any connected graph should meet
//! (docs/method.md, "What follows the network"). Writes `matrix.csv` (one row per run),
//! `matrix.md` (the worst seed per size and family) and `matrix.png` (h_int and tracking by
//! N × family), plus every run's own folder.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use rand::Rng;
use rayon::prelude::*;

use crate::run::{RunStatus, Summary};
use crate::scene::Scene;
use crate::seeds::Stream;
use crate::sweep::{SweepPoint, run_point};

crate::choice! {
    /// A graph family of the matrix: the scene's topologies, or seeded random graphs given
    /// to the scene as `graph.topology = "edges"`.
    pub enum Family {
        Line = "line",
        Ring = "ring",
        Star = "star",
        Complete = "complete",
        /// A uniformly attached random tree: robot k links to one of robots 1..k−1.
        Tree = "tree",
        /// A random tree plus every other pair with probability [`RANDOM_EDGE_PROBABILITY`].
        Random = "random",
    }
}

/// The extra edges' probability of [`Family::Random`].
pub const RANDOM_EDGE_PROBABILITY: f64 = 0.3;

/// What a run of the matrix must meet, over the last second (the summary's `_final` keys).
#[derive(Clone, Copy, Debug)]
pub struct Criteria {
    /// ‖h_int − h_int^d‖ ≤ this × √(N/3) [N].
    pub internal_wrench_per_sqrt_n3_n: f64,
    pub tracking_m: f64,
    pub human_wrench_n: f64,
    pub t_confidence_s: f64,
}

impl Default for Criteria {
    fn default() -> Self {
        Criteria {
            internal_wrench_per_sqrt_n3_n: 2.0,
            tracking_m: 5e-3,
            human_wrench_n: 1.5,
            t_confidence_s: 0.5,
        }
    }
}

impl Criteria {
    pub fn internal_wrench_limit(&self, n: usize) -> f64 {
        self.internal_wrench_per_sqrt_n3_n * (n as f64 / 3.0).sqrt()
    }

    /// The figures a run misses, by name (empty: it passes).
    pub fn missed(&self, n: usize, s: &Summary) -> Vec<&'static str> {
        if s.status != RunStatus::Completed {
            return vec!["status"];
        }
        // A missing or non-finite figure misses too.
        let over = |v: Option<f64>, limit: f64| v.is_none_or(|v| v.is_nan() || v > limit);
        let mut out = vec![];
        if over(
            s.internal_wrench_error_final_N,
            self.internal_wrench_limit(n),
        ) {
            out.push("h_int");
        }
        if over(s.tracking_error_pos_final_m, self.tracking_m) {
            out.push("tracking");
        }
        if over(s.human_wrench_est_error_final_N, self.human_wrench_n) {
            out.push("h_h");
        }
        if over(s.t_confidence_s, self.t_confidence_s) {
            out.push("t_c");
        }
        out
    }
}

/// The edges (1-based, as `graph.edges` takes them) of a seeded random graph of `family`.
pub fn random_edges(family: Family, n: usize, seed: u64) -> Vec<[usize; 2]> {
    let mut rng = Stream::Graph(n).rng(seed);
    let mut edges: Vec<[usize; 2]> = (1..n)
        .map(|k| [rng.random_range(0..k) + 1, k + 1])
        .collect();
    if family == Family::Random {
        for a in 1..=n {
            for b in a + 1..=n {
                let in_tree = edges.iter().any(|e| e == &[a, b] || e == &[b, a]);
                if !in_tree && rng.random::<f64>() < RANDOM_EDGE_PROBABILITY {
                    edges.push([a, b]);
                }
            }
        }
    }
    edges
}

/// One case of the matrix.
#[derive(Clone, Debug)]
pub struct Case {
    pub family: Family,
    pub n: usize,
    pub seed: u64,
}

impl Case {
    /// The scene overrides of this case.
    pub fn overrides(&self) -> Vec<String> {
        let mut o = vec![format!("team.n={}", self.n), format!("seed={}", self.seed)];
        match self.family {
            Family::Tree | Family::Random => {
                let e = random_edges(self.family, self.n, self.seed);
                o.push("graph.topology=edges".into());
                o.push(format!("graph.edges={e:?}"));
            }
            f => o.push(format!("graph.topology={f}")),
        }
        o
    }

    fn folder(&self) -> String {
        format!("{}-n{}-seed{}", self.family, self.n, self.seed)
    }
}

/// The cases: every family at every size (only the line at N = 2, where every family is the
/// one edge), every seed.
pub fn cases(sizes: &[usize], families: &[Family], seeds: &[u64]) -> Vec<Case> {
    let mut out = vec![];
    for &family in families {
        for &n in sizes {
            if n == 2 && family != Family::Line {
                continue;
            }
            for &seed in seeds {
                out.push(Case { family, n, seed });
            }
        }
    }
    out
}

/// One run's row.
pub struct Outcome {
    pub case: Case,
    pub summary: Summary,
    pub missed: Vec<&'static str>,
}

/// Runs the cases of `scene` (with `set` before each case's overrides) into `out`, in
/// parallel; every case's scene is checked before any runs.
pub fn run_matrix(
    scene: &Path,
    cases: &[Case],
    set: &[String],
    out: &Path,
    criteria: &Criteria,
) -> anyhow::Result<Vec<Outcome>> {
    let points: Vec<(Case, SweepPoint)> = cases
        .iter()
        .map(|c| {
            let mut o = set.to_vec();
            o.extend(c.overrides());
            let s = Scene::load(scene, &o)?;
            crate::setup::check(&s).with_context(|| format!("matrix case {}", c.folder()))?;
            let dir = out.join(c.folder());
            Ok((
                c.clone(),
                SweepPoint {
                    overrides: c.overrides(),
                    scene: s,
                    dir,
                },
            ))
        })
        .collect::<anyhow::Result<_>>()?;
    let outcomes: Vec<Outcome> = points
        .into_par_iter()
        .map(|(case, p)| {
            let summary = run_point(&p)?;
            let missed = criteria.missed(case.n, &summary);
            Ok(Outcome {
                case,
                summary,
                missed,
            })
        })
        .collect::<anyhow::Result<_>>()?;
    write_csv(&out.join("matrix.csv"), &outcomes)?;
    write_markdown(&out.join("matrix.md"), &outcomes, criteria)?;
    crate::record::report::matrix_figure(&out.join("matrix.png"), &figure_series(&outcomes))?;
    Ok(outcomes)
}

fn cell(v: Option<f64>) -> String {
    v.map_or_else(String::new, |v| format!("{v}"))
}

fn write_csv(path: &Path, outcomes: &[Outcome]) -> anyhow::Result<()> {
    let mut text = String::from(
        "family,n,seed,status,error,internal_wrench_error_final_N,tracking_error_pos_final_m,\
         human_wrench_est_error_final_N,t_confidence_s,missed\n",
    );
    for o in outcomes {
        let s = &o.summary;
        text += &format!(
            "{},{},{},{},{},{},{},{},{},{}\n",
            o.case.family,
            o.case.n,
            o.case.seed,
            s.status,
            s.error
                .as_deref()
                .unwrap_or("")
                .replace([',', '\n', '\r'], ";"),
            cell(s.internal_wrench_error_final_N),
            cell(s.tracking_error_pos_final_m),
            cell(s.human_wrench_est_error_final_N),
            cell(s.t_confidence_s),
            o.missed.join(";"),
        );
    }
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))
}

/// The worst over seeds of each figure (a run that did not complete counts as infinite).
fn worst(outcomes: &[&Outcome], f: impl Fn(&Summary) -> Option<f64>) -> f64 {
    outcomes
        .iter()
        .map(|o| {
            if o.summary.status == RunStatus::Completed {
                f(&o.summary).unwrap_or(f64::INFINITY)
            } else {
                f64::INFINITY
            }
        })
        .fold(0.0, f64::max)
}

/// Per family and size, the cases of that cell.
fn cells(outcomes: &[Outcome]) -> Vec<(Family, usize, Vec<&Outcome>)> {
    let mut out: Vec<(Family, usize, Vec<&Outcome>)> = vec![];
    for o in outcomes {
        match out
            .iter_mut()
            .find(|(f, n, _)| *f == o.case.family && *n == o.case.n)
        {
            Some(c) => c.2.push(o),
            None => out.push((o.case.family, o.case.n, vec![o])),
        }
    }
    out
}

fn write_markdown(path: &Path, outcomes: &[Outcome], criteria: &Criteria) -> anyhow::Result<()> {
    let fmt = |v: f64, scale: f64, digits: usize| {
        if v.is_finite() {
            format!("{:.*}", digits, v * scale)
        } else {
            "—".into()
        }
    };
    let mut text = format!(
        "Worst seed of each cell: h_int [N] / tracking [mm] / ĥ_h [N] / t_c [s]; limits \
         {}·√(N/3) N, {} mm, {} N, {} s; ✗ names the figures missed, — a run that did not \
         complete.\n\n| family | N | h_int | tracking | ĥ_h | t_c | seeds passing |\n\
         |---|---|---|---|---|---|---|\n",
        criteria.internal_wrench_per_sqrt_n3_n,
        criteria.tracking_m * 1e3,
        criteria.human_wrench_n,
        criteria.t_confidence_s,
    );
    for (family, n, cs) in cells(outcomes) {
        let mut missed: Vec<&str> = cs.iter().flat_map(|o| o.missed.iter().copied()).collect();
        missed.sort_unstable();
        missed.dedup();
        let passing = cs.iter().filter(|o| o.missed.is_empty()).count();
        text += &format!(
            "| {family} | {n} | {} | {} | {} | {} | {passing}/{}{} |\n",
            fmt(worst(&cs, |s| s.internal_wrench_error_final_N), 1.0, 2),
            fmt(worst(&cs, |s| s.tracking_error_pos_final_m), 1e3, 2),
            fmt(worst(&cs, |s| s.human_wrench_est_error_final_N), 1.0, 2),
            fmt(worst(&cs, |s| s.t_confidence_s), 1.0, 3),
            cs.len(),
            if missed.is_empty() {
                String::new()
            } else {
                format!(" ✗ {}", missed.join(", "))
            },
        );
    }
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))
}

/// For the figure: per family, (N, worst h_int, worst tracking) with a run that did not
/// complete left out.
fn figure_series(outcomes: &[Outcome]) -> crate::record::report::FamilySeries {
    let mut out: crate::record::report::FamilySeries = vec![];
    for (family, n, cs) in cells(outcomes) {
        let h = worst(&cs, |s| s.internal_wrench_error_final_N);
        let t = worst(&cs, |s| s.tracking_error_pos_final_m);
        let name = family.to_string();
        let series = match out.iter_mut().find(|(f, _)| *f == name) {
            Some(s) => s,
            None => {
                out.push((name, vec![]));
                out.last_mut().expect("just pushed")
            }
        };
        if h.is_finite() && t.is_finite() {
            series.1.push((n, h, t));
        }
    }
    out
}

/// Parses a comma-separated list for a `comanip matrix` flag.
pub fn parse_list<T: std::str::FromStr>(flag: &str, s: &str) -> anyhow::Result<Vec<T>>
where
    T::Err: std::fmt::Display,
{
    let v: Vec<T> = s
        .split(',')
        .map(str::trim)
        .filter(|x| !x.is_empty())
        .map(|x| {
            x.parse::<T>()
                .map_err(|e| anyhow::anyhow!("{flag}: {x:?}: {e}"))
        })
        .collect::<anyhow::Result<_>>()?;
    if v.is_empty() {
        bail!("{flag}: no values");
    }
    Ok(v)
}

/// The output directory's default.
pub fn default_out(scene_name: &str) -> PathBuf {
    PathBuf::from("runs").join(format!("{scene_name}-matrix"))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Seeded random graphs are connected, repeatable and of the family's shape: a tree has
    /// N − 1 edges; the random graph contains its tree.
    #[test]
    fn random_graphs_are_connected_trees_and_supersets() {
        for n in [2usize, 5, 12] {
            for seed in 1..=4 {
                let tree = random_edges(Family::Tree, n, seed);
                let random = random_edges(Family::Random, n, seed);
                assert_eq!(tree.len(), n - 1);
                assert!(tree.iter().all(|e| random.contains(e)));
                assert_eq!(tree, random_edges(Family::Tree, n, seed));
                for e in [&tree, &random] {
                    let g = crate::control::graph::Graph::from_spec(
                        crate::control::graph::Topology::Edges,
                        e,
                        n,
                        0,
                    );
                    assert!(g.is_ok(), "{n} {seed} {e:?}");
                }
            }
        }
    }
}
