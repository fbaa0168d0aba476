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

/// Runs every point; returns (point, summary) in grid order. Every point's scene is checked
/// before any runs, so a bad value fails fast with its key.
pub fn run_sweep(
    scene: &Path,
    grid: &[GridAxis],
    set: &[String],
    out: &Path,
) -> anyhow::Result<Vec<(Vec<String>, Summary)>> {
    for (k, axis) in grid.iter().enumerate() {
        if grid[..k].iter().any(|a| a.key == axis.key) {
            bail!(
                "--set-grid {} is given twice: give all its values in one --set-grid",
                axis.key
            );
        }
    }
    let pts = points(grid);
    // Every point is checked completely before any runs, reachability of the grasps included
    // (building its world), so a bad value fails fast with its key.
    let scenes: Vec<(Vec<String>, Scene, PathBuf)> = pts
        .into_iter()
        .map(|p| {
            let mut o = set.to_vec();
            o.extend(p.iter().cloned());
            let s = Scene::load(scene, &o)?;
            crate::world::World::build(&s)
                .with_context(|| format!("sweep point {}", p.join(" ")))?;
            let dir = out.join(folder_name(&p));
            Ok((p, s, dir))
        })
        .collect::<anyhow::Result<_>>()?;
    let results: Vec<anyhow::Result<(Vec<String>, Summary)>> = scenes
        .into_par_iter()
        .map(|(p, s, dir)| {
            std::fs::create_dir_all(&dir)
                .with_context(|| format!("cannot create {}", dir.display()))?;
            let outputs = Outputs::new(&dir, s.record.rrd, s.record.metrics);
            let summary = run(&s, &outputs, &RunOptions::default())?;
            eprintln!(
                "{}: {} ({:.1}× real time)",
                p.join(" "),
                summary.status,
                summary.real_time_factor
            );
            Ok((p, summary))
        })
        .collect();
    let results: Vec<(Vec<String>, Summary)> =
        results.into_iter().collect::<anyhow::Result<_>>()?;
    write_table(&out.join("sweep.csv"), grid, &results)?;
    Ok(results)
}

/// `sweep.csv`: the swept keys, the point's `status` and `error` (commas replaced by `;`), then
/// every top-level number (or boolean, as 0/1) of the summary.
fn write_table(
    path: &Path,
    grid: &[GridAxis],
    results: &[(Vec<String>, Summary)],
) -> anyhow::Result<()> {
    let rows: Vec<serde_json::Map<String, serde_json::Value>> = results
        .iter()
        .map(|(_, s)| match serde_json::to_value(s) {
            Ok(serde_json::Value::Object(m)) => m,
            _ => Default::default(),
        })
        .collect();
    let columns: Vec<String> = rows
        .first()
        .map(|m| {
            m.iter()
                .filter(|(_, v)| v.is_number() || v.is_boolean() || v.is_null())
                .map(|(k, _)| k.clone())
                .collect()
        })
        .unwrap_or_default();
    let mut text = grid
        .iter()
        .map(|a| a.key.clone())
        .chain(["status".to_owned(), "error".to_owned()])
        .chain(columns.iter().cloned())
        .collect::<Vec<_>>()
        .join(",");
    text.push('\n');
    for ((point, summary), row) in results.iter().zip(&rows) {
        let mut cells: Vec<String> = point
            .iter()
            .map(|kv| kv.split_once('=').map_or("", |x| x.1).to_owned())
            .collect();
        cells.push(summary.status.clone());
        // The error text in one cell: no field or row separators.
        cells.push(
            summary
                .error
                .as_deref()
                .unwrap_or("")
                .replace([',', '\n', '\r'], ";"),
        );
        for c in &columns {
            cells.push(match row.get(c) {
                Some(serde_json::Value::Number(n)) => n.to_string(),
                Some(serde_json::Value::Bool(b)) => (*b as u8).to_string(),
                _ => String::new(),
            });
        }
        text.push_str(&cells.join(","));
        text.push('\n');
    }
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))
}
