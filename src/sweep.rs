//! `comanip sweep`: a scene run over the Cartesian product of `--set-grid key=v1,v2,…` lists,
//! in parallel on all cores (rayon; each run is single-threaded), one output folder per point
//! plus `sweep.csv` with one row per point: the swept values then every numeric figure of the
//! point's `summary.json`.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use rayon::prelude::*;

use crate::record::Outputs;
use crate::run::{RunOptions, Summary, run};
use crate::scene::Scene;

/// One `key=v1,v2,…` axis of the grid.
#[derive(Clone, Debug)]
pub struct GridAxis {
    pub key: String,
    pub values: Vec<String>,
}

impl GridAxis {
    pub fn parse(s: &str) -> anyhow::Result<GridAxis> {
        let Some((key, vals)) = s.split_once('=') else {
            bail!(
                "--set-grid expects key=v1,v2,… or key=v1;v2;… (e.g. gains.r_v=0.1,1,10), found {s:?}"
            );
        };
        // Values are separated by ';' when any is given (arrays contain commas), else by ','.
        let sep = if vals.contains(';') { ';' } else { ',' };
        let values: Vec<String> = vals
            .split(sep)
            .map(|v| v.trim().to_owned())
            .filter(|v| !v.is_empty())
            .collect();
        if values.is_empty() {
            bail!("--set-grid {key}: no values");
        }
        Ok(GridAxis {
            key: key.trim().to_owned(),
            values,
        })
    }
}

/// The grid's points as lists of `key=value` overrides.
pub fn points(grid: &[GridAxis]) -> Vec<Vec<String>> {
    let mut pts: Vec<Vec<String>> = vec![vec![]];
    for axis in grid {
        pts = pts
            .into_iter()
            .flat_map(|p| {
                axis.values.iter().map(move |v| {
                    let mut q = p.clone();
                    q.push(format!("{}={v}", axis.key));
                    q
                })
            })
            .collect();
    }
    pts
}

/// A folder name for a point: `key=value` pairs joined by `,`, unsafe characters replaced.
fn folder_name(point: &[String]) -> String {
    point
        .join(",")
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "=.,_-".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// One point of a sweep: its overrides (`key=value`, grid order), its checked scene and its
/// output folder.
#[derive(Clone, Debug)]
pub struct SweepPoint {
    pub overrides: Vec<String>,
    pub scene: Scene,
    pub dir: PathBuf,
}

/// Checks the grid and every point's scene completely, reachability of the grasps included
/// (building its world), before anything runs, so a bad value fails fast with its key.
pub fn prepare(
    scene: &Path,
    grid: &[GridAxis],
    set: &[String],
    out: &Path,
) -> anyhow::Result<Vec<SweepPoint>> {
    for (k, axis) in grid.iter().enumerate() {
        if grid[..k].iter().any(|a| a.key == axis.key) {
            bail!(
                "--set-grid {} is given twice: give all its values in one --set-grid",
                axis.key
            );
        }
    }
    points(grid)
        .into_iter()
        .map(|p| {
            let mut o = set.to_vec();
            o.extend(p.iter().cloned());
            let s = Scene::load(scene, &o)?;
            crate::setup::check(&s).with_context(|| format!("sweep point {}", p.join(" ")))?;
            let dir = out.join(folder_name(&p));
            Ok(SweepPoint {
                overrides: p,
                scene: s,
                dir,
            })
        })
        .collect()
}

/// Runs one point into its folder.
pub fn run_point(p: &SweepPoint) -> anyhow::Result<Summary> {
    std::fs::create_dir_all(&p.dir)
        .with_context(|| format!("cannot create {}", p.dir.display()))?;
    let outputs = Outputs::new(&p.dir, p.scene.record.rrd, p.scene.record.metrics);
    let summary = run(&p.scene, &outputs, &RunOptions::default())?;
    eprintln!(
        "{}: {} ({:.1}× real time)",
        p.overrides.join(" "),
        summary.status,
        summary.real_time_factor
    );
    Ok(summary)
}

/// Runs every point; returns (point, summary) in grid order and writes `out/sweep.csv`.
pub fn run_sweep(
    scene: &Path,
    grid: &[GridAxis],
    set: &[String],
    out: &Path,
) -> anyhow::Result<Vec<(Vec<String>, Summary)>> {
    let pts = prepare(scene, grid, set, out)?;
    let results: Vec<(Vec<String>, Summary)> = pts
        .into_par_iter()
        .map(|p| Ok((p.overrides.clone(), run_point(&p)?)))
        .collect::<anyhow::Result<_>>()?;
    let keys: Vec<String> = grid.iter().map(|a| a.key.clone()).collect();
    let rows: Vec<(Vec<String>, serde_json::Value)> = results
        .iter()
        .map(|(p, s)| (p.clone(), serde_json::to_value(s).unwrap_or_default()))
        .collect();
    let path = out.join("sweep.csv");
    std::fs::write(&path, table_csv(&keys, &rows))
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(results)
}

/// The table of a sweep, header first: the swept keys, each point's `status` and `error`
/// (commas and line breaks replaced by `;`), then every top-level number (or boolean, as
/// 0/1) of the summaries (the columns of the first summary that has numbers; a point without
/// a summary, say a lost worker, has only its status and error).
pub fn table(keys: &[String], results: &[(Vec<String>, serde_json::Value)]) -> Vec<Vec<String>> {
    let columns: Vec<String> = results
        .iter()
        .filter_map(|(_, v)| v.as_object())
        .map(|m| {
            m.iter()
                // `status` and `error` have their own columns, first.
                .filter(|(k, _)| !matches!(k.as_str(), "status" | "error"))
                .filter(|(_, v)| v.is_number() || v.is_boolean() || v.is_null())
                .map(|(k, _)| k.clone())
                .collect::<Vec<_>>()
        })
        .find(|c: &Vec<String>| c.len() > 2)
        .unwrap_or_default();
    let header = keys
        .iter()
        .cloned()
        .chain(["status".to_owned(), "error".to_owned()])
        .chain(columns.iter().cloned())
        .collect();
    let mut rows = vec![header];
    for (point, summary) in results {
        let text = |k: &str| summary.get(k).and_then(|v| v.as_str()).unwrap_or("");
        let mut cells: Vec<String> = point
            .iter()
            .map(|kv| kv.split_once('=').map_or("", |x| x.1).to_owned())
            .collect();
        cells.push(text("status").to_owned());
        cells.push(text("error").replace([',', '\n', '\r'], ";"));
        for c in &columns {
            cells.push(match summary.get(c) {
                Some(serde_json::Value::Number(n)) => n.to_string(),
                Some(serde_json::Value::Bool(b)) => (*b as u8).to_string(),
                _ => String::new(),
            });
        }
        rows.push(cells);
    }
    rows
}

/// [`table`] as `sweep.csv` text.
pub fn table_csv(keys: &[String], results: &[(Vec<String>, serde_json::Value)]) -> String {
    table(keys, results)
        .iter()
        .map(|r| r.join(",") + "\n")
        .collect()
}
