//! `comanip baselines`: the paper's law against the baselines (docs/controllers.md) on one
//! scene and the same seeds, in parallel on all cores. Every (law, seed) runs the scene with
//! `team.law` and `seed` set, and nothing else changed, into its own folder; then
//! `baselines.csv` has one row per run, `baselines.md` the table a paper needs (internal
//! wrench, tracking, human effort, control effort, per law over the seeds) and
//! `baselines.png` the same four signals over time for the first seed.

use std::path::Path;

use anyhow::Context;
use rayon::prelude::*;

use crate::record::report::Table;
use crate::run::{RunStatus, Summary};
use crate::scene::Scene;
use crate::sweep::{SweepPoint, run_point};

/// The laws `comanip baselines` compares unless told otherwise.
pub const DEFAULT_LAWS: &str = "paper,impedance,centralized";

/// One run of the comparison.
pub struct Outcome {
    pub law: String,
    pub seed: u64,
    pub summary: Summary,
}

fn folder(law: &str, seed: u64) -> String {
    format!("{law}-seed{seed}")
}

/// Runs every law at every seed of `scene` (with `set` before `team.law` and `seed`) into
/// `out`, after checking every run's scene (an unknown law is refused here, by name); writes
/// the table and the figure and returns the runs in (law, seed) order.
pub fn run_baselines(
    scene: &Path,
    laws: &[String],
    seeds: &[u64],
    set: &[String],
    out: &Path,
) -> anyhow::Result<Vec<Outcome>> {
    let mut points = vec![];
    for law in laws {
        for &seed in seeds {
            let overrides = vec![format!("team.law={law}"), format!("seed={seed}")];
            let mut all = set.to_vec();
            all.extend(overrides.iter().cloned());
            let s = Scene::load(scene, &all)?;
            crate::setup::check(&s).with_context(|| format!("law {law}, seed {seed}"))?;
            points.push((
                law.clone(),
                seed,
                SweepPoint {
                    overrides,
                    scene: s,
                    dir: out.join(folder(law, seed)),
                },
            ));
        }
    }
    let outcomes: Vec<Outcome> = points
        .into_par_iter()
        .map(|(law, seed, p)| {
            Ok(Outcome {
                law,
                seed,
                summary: run_point(&p)?,
            })
        })
        .collect::<anyhow::Result<_>>()?;
    let write = |name: &str, text: String| {
        let path = out.join(name);
        std::fs::write(&path, text).with_context(|| format!("cannot write {}", path.display()))
    };
    write("baselines.csv", csv(&outcomes))?;
    write("baselines.md", markdown(&outcomes, laws))?;
    // The figure from the first seed's recordings (runs without metrics.csv are left out).
    let first: Vec<(String, Table)> = laws
        .iter()
        .filter_map(|law| {
            let path = out.join(folder(law, seeds[0])).join("metrics.csv");
            path.exists()
                .then(|| Ok((law.clone(), Table::read(&path)?)))
        })
        .collect::<anyhow::Result<_>>()?;
    if !first.is_empty() {
        crate::record::report::baselines_figure(&out.join("baselines.png"), &first, seeds[0])?;
    }
    Ok(outcomes)
}

/// A figure of a run: what the table shows, by name, unit and scale to its unit.
struct Figure {
    column: &'static str,
    title: &'static str,
    /// From the summary's unit to the table's.
    scale: f64,
    get: fn(&Summary) -> Option<f64>,
}

const FIGURES: [Figure; 7] = [
    Figure {
        column: "internal_wrench_error_p50_N",
        title: "h_int p50 [N]",
        scale: 1.0,
        get: |s| s.internal_wrench_error_p50_N,
    },
    Figure {
        column: "internal_wrench_error_final_N",
        title: "h_int final [N]",
        scale: 1.0,
        get: |s| s.internal_wrench_error_final_N,
    },
    Figure {
        column: "tracking_error_pos_rms_m",
        title: "tracking RMS [mm]",
        scale: 1e3,
        get: |s| s.tracking_error_pos_rms_m,
    },
    Figure {
        column: "tracking_error_pos_final_m",
        title: "tracking final [mm]",
        scale: 1e3,
        get: |s| s.tracking_error_pos_final_m,
    },
    Figure {
        column: "human_force_mean_N",
        title: "human effort ‖f_h‖ mean [N]",
        scale: 1.0,
        get: |s| s.human_force_mean_N,
    },
    Figure {
        column: "control_norm_mean",
        title: "control effort ‖u‖ mean [N·m, N]",
        scale: 1.0,
        get: |s| Some(s.control_norm_mean),
    },
    Figure {
        column: "saturated_ticks",
        title: "saturated ticks (all robots)",
        scale: 1.0,
        get: |s| Some(s.saturation_ticks.iter().sum::<u64>() as f64),
    },
];

fn csv(outcomes: &[Outcome]) -> String {
    let mut text = String::from("law,seed,status,error");
    for f in &FIGURES {
        text += ",";
        text += f.column;
    }
    text += "\n";
    for o in outcomes {
        let s = &o.summary;
        text += &format!(
            "{},{},{},{}",
            o.law,
            o.seed,
            s.status,
            s.error
                .as_deref()
                .unwrap_or("")
                .replace([',', '\n', '\r'], ";")
        );
        for f in &FIGURES {
            text += ",";
            text += &(f.get)(s).map_or_else(String::new, |v| v.to_string());
        }
        text += "\n";
    }
    text
}

/// Per law, the mean over its completed seeds and the worst in brackets (over its runs up to
/// where they stopped when none completed), the seeds that did not complete with their error,
/// and every other law's internal wrench against the paper law's, seed by seed.
fn markdown(outcomes: &[Outcome], laws: &[String]) -> String {
    let completed = |law: &str| -> Vec<&Outcome> {
        outcomes
            .iter()
            .filter(|o| o.law == law && o.summary.status == RunStatus::Completed)
            .collect()
    };
    let mut text = format!(
        "Mean over the completed seeds (worst in brackets) of {} seed(s) per law.\n\n| law | \
         completed |",
        outcomes.iter().filter(|o| o.law == laws[0]).count()
    );
    for f in &FIGURES {
        text += &format!(" {} |", f.title);
    }
    text += "\n|---|---|";
    text += &"---|".repeat(FIGURES.len());
    text += "\n";
    let mut failures = String::new();
    let mut stopped_only = false;
    for law in laws {
        let runs: Vec<&Outcome> = outcomes.iter().filter(|o| o.law == *law).collect();
        let done = completed(law);
        // A law no seed of which completed still has figures up to where its runs stopped.
        let (used, mark) = if done.is_empty() {
            stopped_only = true;
            (runs.clone(), "†")
        } else {
            (done.clone(), "")
        };
        text += &format!("| {law}{mark} | {}/{} |", done.len(), runs.len());
        for f in &FIGURES {
            let v: Vec<f64> = used.iter().filter_map(|o| (f.get)(&o.summary)).collect();
            text += &if v.is_empty() {
                " — |".to_owned()
            } else {
                let mean = v.iter().sum::<f64>() / v.len() as f64 * f.scale;
                let worst = v.iter().fold(f64::NEG_INFINITY, |a, b| a.max(*b)) * f.scale;
                format!(" {} ({}) |", sig(mean), sig(worst))
            };
        }
        text += "\n";
        for o in runs
            .iter()
            .filter(|o| o.summary.status != RunStatus::Completed)
        {
            failures += &format!(
                "- {law}, seed {}: {} after {:.3} s: {}\n",
                o.seed,
                o.summary.status,
                o.summary.sim_time_s,
                o.summary.error.as_deref().unwrap_or("")
            );
        }
    }
    if stopped_only {
        text += "\n† No seed completed: the figures are over each run up to where it stopped (a \
                 `final` figure needs the last second).\n";
    }
    if !failures.is_empty() {
        text += "\nRuns that did not complete:\n\n";
        text += &failures;
    }
    let paper = crate::control::laws::PAPER;
    let ours = completed(paper);
    for law in laws.iter().filter(|l| *l != paper) {
        if ours.is_empty() {
            break;
        }
        // The seeds both completed; else, the other law's runs up to where they stopped.
        let pairs = |theirs: Vec<&Outcome>| -> Vec<(f64, f64)> {
            ours.iter()
                .filter_map(|p| {
                    let other = theirs.iter().find(|o| o.seed == p.seed)?;
                    Some((
                        p.summary.internal_wrench_error_p50_N?,
                        other.summary.internal_wrench_error_p50_N?,
                    ))
                })
                .collect()
        };
        let (pairs, how) = match pairs(completed(law)) {
            p if !p.is_empty() => (p, "both completed"),
            _ => (
                pairs(outcomes.iter().filter(|o| o.law == *law).collect()),
                "the paper's completed, against the other's up to where it stopped",
            ),
        };
        text += &if pairs.is_empty() {
            format!("\nInternal wrench (p50): no seed to compare {law} with the {paper} law.\n")
        } else {
            let ratios: Vec<f64> = pairs.iter().map(|(p, o)| o / p).collect();
            let (lo, hi) = ratios
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), r| {
                    (a.min(*r), b.max(*r))
                });
            format!(
                "\nInternal wrench (p50): {law}'s is {}× to {}× the {paper} law's, on {} seed(s) \
                 ({how}).\n",
                sig(lo),
                sig(hi),
                pairs.len(),
            )
        };
    }
    text
}

/// Three significant digits (a whole number, such as a count of ticks, as it is).
fn sig(v: f64) -> String {
    if v == 0.0 || !v.is_finite() || (v.fract() == 0.0 && v.abs() < 1e15) {
        return format!("{v}");
    }
    let digits = (2 - v.abs().log10().floor() as i32).max(0) as usize;
    format!("{v:.digits$}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn three_significant_digits() {
        for (v, s) in [
            (0.012345, "0.0123"),
            (1.2345, "1.23"),
            (541.2, "541"),
            (12345.0, "12345"),
        ] {
            assert_eq!(sig(v), s);
        }
    }
}
