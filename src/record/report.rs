//! `comanip report`: PNG figures (plotters) like the paper's Figs. 7–16 from a run's
//! `metrics.csv`, or overlays of every point of a sweep.
//!
//! The font is DejaVu Sans, embedded (assets/fonts, its licence beside it), so figures render
//! the same on any machine.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use plotters::prelude::*;

use super::names::{self, per_robot};

const FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;
type Draw<'d> = &'d dyn Fn(&[Area]) -> anyhow::Result<()>;

/// metrics.csv in memory.
pub struct Table {
    pub columns: HashMap<String, Vec<f64>>,
}

impl Table {
    pub fn read(path: &Path) -> anyhow::Result<Table> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        let mut lines = text.lines();
        let header: Vec<String> = lines
            .next()
            .context("empty metrics.csv")?
            .split(',')
            .map(str::to_owned)
            .collect();
        let mut cols: Vec<Vec<f64>> = vec![vec![]; header.len()];
        let rows: Vec<&str> = lines.collect();
        for (n, line) in rows.iter().enumerate() {
            let fields: Vec<&str> = line.split(',').collect();
            if fields.len() != header.len() {
                // A run killed mid-write (SIGKILL, a full disk) can leave its last row cut off:
                // that row is dropped; a short row anywhere else means the file is damaged.
                if n + 1 == rows.len() {
                    tracing::warn!(
                        "{}: the last row has {} of {} fields (cut off); it is left out",
                        path.display(),
                        fields.len(),
                        header.len()
                    );
                    break;
                }
                anyhow::bail!(
                    "{}: row {} has {} fields, the header {}",
                    path.display(),
                    n + 2,
                    fields.len(),
                    header.len()
                );
            }
            let values = fields
                .iter()
                .map(|v| {
                    v.parse::<f64>().with_context(|| {
                        format!("{}: row {}: {v:?} is not a number", path.display(), n + 2)
                    })
                })
                .collect::<anyhow::Result<Vec<f64>>>();
            match values {
                Ok(values) => {
                    for (c, x) in cols.iter_mut().zip(values) {
                        c.push(x);
                    }
                }
                // A last row cut inside a number.
                Err(_) if n + 1 == rows.len() => break,
                Err(e) => return Err(e),
            }
        }
        Ok(Table {
            columns: header.into_iter().zip(cols).collect(),
        })
    }

    pub fn get(&self, name: &str) -> Option<&[f64]> {
        self.columns.get(name).map(Vec::as_slice)
    }
}

/// One line of a panel.
struct Line<'a> {
    label: String,
    t: &'a [f64],
    v: Vec<f64>,
    color: RGBColor,
    dashed: bool,
}

/// Draws one panel with its lines, an optional vertical marker, time from `t0` to `t1`.
fn panel(
    area: &Area,
    title: &str,
    y_label: &str,
    lines: &[Line],
    (t0, t1): (f64, f64),
    marker: Option<f64>,
) -> anyhow::Result<()> {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for l in lines {
        for (t, v) in l.t.iter().zip(&l.v) {
            if *t >= t0 && *t <= t1 && v.is_finite() {
                lo = lo.min(*v);
                hi = hi.max(*v);
            }
        }
    }
    if !lo.is_finite() {
        lo = 0.0;
        hi = 1.0;
    }
    let pad = ((hi - lo) * 0.08).max(1e-9);
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("dejavu", 18))
        .margin(8)
        .x_label_area_size(32)
        .y_label_area_size(60)
        .build_cartesian_2d(t0..t1, (lo - pad)..(hi + pad))?;
    chart
        .configure_mesh()
        .x_desc("t [s]")
        .y_desc(y_label)
        .label_style(("dejavu", 12))
        .draw()?;
    for l in lines {
        // At most ~4000 points per line: enough for a figure, fast to draw.
        let idx: Vec<usize> = (0..l.t.len())
            .filter(|&k| l.t[k] >= t0 && l.t[k] <= t1)
            .collect();
        let step = (idx.len() / 4000).max(1);
        let pts: Vec<(f64, f64)> = idx
            .iter()
            .step_by(step)
            .map(|&k| (l.t[k], l.v[k]))
            .collect();
        let style = l.color.stroke_width(2);
        let series = if l.dashed {
            chart.draw_series(DashedLineSeries::new(pts, 6, 4, style))?
        } else {
            chart.draw_series(LineSeries::new(pts, style))?
        };
        let c = l.color;
        series
            .label(l.label.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], c.stroke_width(2)));
    }
    if let Some(m) = marker.filter(|m| *m >= t0 && *m <= t1) {
        chart.draw_series(LineSeries::new(
            vec![(m, lo - pad), (m, hi + pad)],
            BLACK.stroke_width(1),
        ))?;
    }
    legend(&mut chart)
}

/// The figures' legend box: white, framed, the embedded font.
fn legend<'a, 'b: 'a>(
    chart: &mut ChartContext<
        'a,
        BitMapBackend<'b>,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
) -> anyhow::Result<()> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("dejavu", 12))
        .draw()?;
    Ok(())
}

fn norm3(t: &Table, base: &str) -> Option<Vec<f64>> {
    let (x, y, z) = (
        t.get(&format!("{base}/x"))?,
        t.get(&format!("{base}/y"))?,
        t.get(&format!("{base}/z"))?,
    );
    Some(
        x.iter()
            .zip(y)
            .zip(z)
            .map(|((a, b), c)| (a * a + b * b + c * c).sqrt())
            .collect(),
    )
}

/// One line per robot of the signal `plots/robot_i/<what>`.
fn robot_lines<'a>(table: &'a Table, t: &'a [f64], what: &str) -> Vec<Line<'a>> {
    (1..=robots(table))
        .filter_map(|r| {
            table.get(&names::robot(r, what)).map(|v| Line {
                label: format!("robot {r}"),
                t,
                v: v.to_vec(),
                color: PALETTE[(r - 1) % 6],
                dashed: false,
            })
        })
        .collect()
}

fn robots(t: &Table) -> usize {
    (1..)
        .take_while(|r| t.get(&names::robot(*r, per_robot::TORQUE_NORM)).is_some())
        .count()
}

/// What the figures of a run are drawn from.
struct RunData<'a> {
    table: &'a Table,
    t: &'a [f64],
    span: (f64, f64),
    /// The leader's t_c, marked on the figures (from summary.json).
    t_c: Option<f64>,
}

/// Where the figures go, and what was written.
struct Sheet<'a> {
    out: &'a Path,
    written: Vec<PathBuf>,
}

impl Sheet<'_> {
    /// A PNG of `rows` panels, 1100 px wide.
    fn figure(&mut self, name: &str, rows: usize, draw: Draw) -> anyhow::Result<()> {
        let path = self.out.join(name);
        {
            let root = BitMapBackend::new(&path, (1100, 330 * rows as u32)).into_drawing_area();
            root.fill(&WHITE)?;
            let areas = root.split_evenly((rows, 1));
            draw(&areas)?;
            root.present()?;
        }
        self.written.push(path);
        Ok(())
    }
}

/// Figures of one run directory; returns the files written.
pub fn report_run(run: &Path, out: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let table = Table::read(&run.join("metrics.csv"))?;
    // A run without its summary (or one written by another version) is drawn without t_c.
    let summary: Option<crate::sim::summary::Summary> =
        std::fs::read_to_string(run.join("summary.json"))
            .ok()
            .and_then(|s| serde_json::from_str(&s).ok());
    let t = table.get("time_s").context("metrics.csv has no time_s")?;
    let data = RunData {
        table: &table,
        t,
        span: (
            t.first().copied().unwrap_or(0.0),
            t.last().copied().unwrap_or(1.0),
        ),
        t_c: summary.and_then(|s| s.t_confidence_s),
    };
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let mut sheet = Sheet {
        out,
        written: vec![],
    };
    fig07(&data, &mut sheet)?;
    fig08(&data, &mut sheet)?;
    fig09(&data, &mut sheet)?;
    fig10(&data, &mut sheet)?;
    control_norms(&data, &mut sheet)?;
    Ok(sheet.written)
}

/// Fig. 7: the human parameters and their estimates, with t_c (with the leader's layer).
fn fig07(c: &RunData, sheet: &mut Sheet) -> anyhow::Result<()> {
    let (table, t, span, t_c) = (c.table, c.t, c.span, c.t_c);
    let col = |name: &str| table.get(name).map(<[f64]>::to_vec);
    let axes = ["x", "y", "z"];
    // Fig. 7: the human parameters and their estimates, with t_c.
    if table
        .get(&names::axis(names::LEADER_PI_HAT, "k_x"))
        .is_some()
    {
        sheet.figure("fig07_human_parameters.png", 3, &|a| {
            for (row, (what, unit)) in [
                ("d", "d_h [N·s/m]"),
                ("k", "k_h [N/m]"),
                ("kp", "K_h p_h,d [N]"),
            ]
            .iter()
            .enumerate()
            {
                let mut lines = vec![];
                for (k, ax) in axes.iter().enumerate() {
                    for (est, dashed) in
                        [(names::LEADER_PI_TRUE, false), (names::LEADER_PI_HAT, true)]
                    {
                        if let Some(v) = col(&names::axis(est, &format!("{what}_{ax}"))) {
                            lines.push(Line {
                                label: format!(
                                    "{what}_{ax} {}",
                                    if dashed { "estimate" } else { "true" }
                                ),
                                t,
                                v,
                                color: PALETTE[k],
                                dashed,
                            });
                        }
                    }
                }
                panel(
                    &a[row],
                    &format!("human {what} (t_c marked)"),
                    unit,
                    &lines,
                    span,
                    t_c,
                )?;
            }
            Ok(())
        })?;
    }
    Ok(())
}

/// Fig. 8: the object's position against x_v and x_r,d.
fn fig08(c: &RunData, sheet: &mut Sheet) -> anyhow::Result<()> {
    let (table, t, span, t_c) = (c.table, c.t, c.span, c.t_c);
    let col = |name: &str| table.get(name).map(<[f64]>::to_vec);
    let axes = ["x", "y", "z"];
    // Fig. 8: object position vs x_v, x_r,d.
    sheet.figure("fig08_object_position.png", 3, &|a| {
        for (k, ax) in axes.iter().enumerate() {
            let mut lines = vec![];
            for (name, label, c, dashed) in [
                (names::HUMAN_POSITION, "object (Σ_h)", 0, false),
                (names::LEADER_X_V, "x_v", 1, false),
                (names::LEADER_X_RD, "x_r,d", 4, true),
            ] {
                if let Some(v) = col(&format!("{name}/{ax}")) {
                    lines.push(Line {
                        label: label.into(),
                        t,
                        v,
                        color: PALETTE[c],
                        dashed,
                    });
                }
            }
            panel(&a[k], &format!("position {ax}"), "[m]", &lines, span, t_c)?;
        }
        Ok(())
    })?;
    Ok(())
}

/// Fig. 9: the human-wrench estimation error and the internal wrench, whole and first 50 ms.
fn fig09(c: &RunData, sheet: &mut Sheet) -> anyhow::Result<()> {
    let (table, t, span) = (c.table, c.t, c.span);
    // Fig. 9: human-wrench estimation error and internal wrench, full and first 50 ms.
    sheet.figure("fig09_wrench_errors.png", 4, &|a| {
        for (row, (what, title)) in [
            ("human_wrench_est_error_N", "‖ĥ_h − h_h‖ [N]"),
            ("internal_wrench_N", "‖h_int,i‖ [N]"),
        ]
        .iter()
        .enumerate()
        {
            let lines = robot_lines(table, t, what);
            panel(&a[2 * row], title, "", &lines, span, None)?;
            panel(
                &a[2 * row + 1],
                &format!("{title}, first 50 ms"),
                "",
                &lines,
                (span.0, (span.0 + 0.05).min(span.1)),
                None,
            )?;
        }
        Ok(())
    })?;
    Ok(())
}

/// Fig. 10: the tracking error and the followers' estimate error (with the leader's layer).
fn fig10(c: &RunData, sheet: &mut Sheet) -> anyhow::Result<()> {
    let (table, t, span, t_c) = (c.table, c.t, c.span, c.t_c);
    // Fig. 10: tracking error ‖p_v − p_o‖ and followers' estimate error.
    if norm3(table, names::LEADER_X_V).is_some() && norm3(table, names::HUMAN_POSITION).is_some() {
        sheet.figure("fig10_tracking.png", 2, &|a| {
            let e = tracking_error(table).unwrap_or_default();
            panel(
                &a[0],
                "‖p_v − p_o‖",
                "[m]",
                &[Line {
                    label: "object".into(),
                    t,
                    v: e,
                    color: PALETTE[0],
                    dashed: false,
                }],
                span,
                t_c,
            )?;
            let lines = robot_lines(table, t, "trajectory_est_error");
            panel(&a[1], "‖^iχ̂_v − χ_v‖ (followers)", "", &lines, span, None)
        })?;
    }
    Ok(())
}

/// The robots' control effort ‖τ_i‖.
fn control_norms(c: &RunData, sheet: &mut Sheet) -> anyhow::Result<()> {
    let (table, t, span) = (c.table, c.t, c.span);
    // Control effort.
    sheet.figure("control_norms.png", 1, &|a| {
        let lines = robot_lines(table, t, "torque_norm");
        panel(&a[0], "‖τ_i‖", "[N·m, N]", &lines, span, None)
    })?;
    Ok(())
}

/// Overlays of every point of a sweep directory (the Figs. 11–16 style).
/// The points of a sweep folder that have a metrics.csv, in the order of their swept values
/// (folders are named `key=value,…`; a numeric value sorts numerically, so 500 comes before
/// 2500).
fn sweep_points(dir: &Path) -> anyhow::Result<Vec<(String, Table)>> {
    let mut points: Vec<(String, Table)> = vec![];
    let mut entries: Vec<_> = std::fs::read_dir(dir)?
        .flatten()
        .filter(|e| e.path().join("metrics.csv").exists())
        .collect();
    // Points in the order of their swept values (folders are named `key=value,…`; a numeric
    // value sorts numerically, so 500 comes before 2500).
    let value = |name: &str| -> Vec<f64> {
        name.split(',')
            .filter_map(|kv| kv.split('=').nth(1)?.parse().ok())
            .collect()
    };
    entries.sort_by(|a, b| {
        let (na, nb) = (a.file_name(), b.file_name());
        let (va, vb) = (value(&na.to_string_lossy()), value(&nb.to_string_lossy()));
        va.partial_cmp(&vb)
            .unwrap_or(std::cmp::Ordering::Equal)
            .then(na.cmp(&nb))
    });
    for e in entries {
        points.push((
            e.file_name().to_string_lossy().into_owned(),
            Table::read(&e.path().join("metrics.csv"))?,
        ));
    }
    Ok(points)
}

/// One overlay of every point's `f` (and, dashed grey, the reference signal of the first).
fn overlay(
    path: &Path,
    points: &[(String, Table)],
    (title, unit): (&str, &str),
    reference: Option<&str>,
    f: &dyn Fn(&Table) -> Option<Vec<f64>>,
) -> anyhow::Result<()> {
    {
        let root = BitMapBackend::new(&path, (1100, 420)).into_drawing_area();
        root.fill(&WHITE)?;
        let mut lines: Vec<Line> = points
            .iter()
            .enumerate()
            .filter_map(|(k, (label, t))| {
                Some(Line {
                    label: label.clone(),
                    t: t.get("time_s")?,
                    v: f(t)?,
                    color: PALETTE[k % 6],
                    dashed: k >= 6,
                })
            })
            .collect();
        // The reference (the same at every point that does not change it) from the first.
        if let (Some(key), Some((_, t))) = (reference, points.first())
            && let (Some(time), Some(v)) = (t.get("time_s"), t.get(key))
        {
            lines.push(Line {
                label: "x_r,d".into(),
                t: time,
                v: v.to_vec(),
                color: RGBColor(128, 128, 128),
                dashed: true,
            });
        }
        let t0 = lines
            .iter()
            .filter_map(|l| l.t.first())
            .fold(f64::INFINITY, |a, b| a.min(*b));
        let t1 = lines
            .iter()
            .filter_map(|l| l.t.last())
            .fold(f64::NEG_INFINITY, |a, b| a.max(*b));
        panel(&root, title, unit, &lines, (t0, t1), None)?;
        root.present()?;
    }
    Ok(())
}

/// Figures of a sweep folder: the trends table and one overlay per signal; returns the files
/// written.
pub fn report_sweep(dir: &Path, out: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let points = sweep_points(dir)?;
    std::fs::create_dir_all(out)?;
    let mut written = sweep_trends(dir, out)?;
    if points.is_empty() {
        if written.is_empty() {
            bail!(
                "{}: no point folder with a metrics.csv (write sweeps with record.metrics = true)",
                dir.display()
            );
        }
        tracing::warn!(
            "{}: no point has a metrics.csv (record.metrics = false): only the trends figure",
            dir.display()
        );
        return Ok(written);
    }
    let (x_rd_x, x_rd_y) = (
        names::axis(names::LEADER_X_RD, "x"),
        names::axis(names::LEADER_X_RD, "y"),
    );
    for (name, title, unit, reference, f) in [
        (
            "sweep_object_x.png",
            "object x (dashed: the robots' x_r,d)",
            "[m]",
            Some(x_rd_x.as_str()),
            Box::new(|t: &Table| {
                t.get(&names::axis(names::HUMAN_POSITION, "x"))
                    .map(<[f64]>::to_vec)
            }) as Box<dyn Fn(&Table) -> Option<Vec<f64>>>,
        ),
        (
            "sweep_object_y.png",
            "object y (dashed: the robots' x_r,d)",
            "[m]",
            Some(x_rd_y.as_str()),
            Box::new(|t: &Table| {
                t.get(&names::axis(names::HUMAN_POSITION, "y"))
                    .map(<[f64]>::to_vec)
            }),
        ),
        (
            "sweep_human_force.png",
            "‖f_h‖ (Fig. 12)",
            "[N]",
            None,
            Box::new(|t: &Table| norm3(t, names::HUMAN_FORCE)),
        ),
        (
            "sweep_control_norm.png",
            "‖u‖ = ‖[τ_1; …; τ_N]‖ (Figs. 13, 16)",
            "[N·m, N]",
            None,
            Box::new(|t: &Table| stacked_norm(t, per_robot::TORQUE_NORM)),
        ),
    ] {
        let path = out.join(name);
        overlay(&path, &points, (title, unit), reference, &*f)?;
        written.push(path);
    }
    Ok(written)
}

/// `sweep_trends.png`: the shared-motion means of every point against the swept value (one
/// swept key; a log axis when it spans ≥ 100×) — the trends the paper's Figs. 11–16 show.
/// Nothing when the sweep has several keys or non-numeric values.
fn sweep_trends(dir: &Path, out: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let text = std::fs::read_to_string(dir.join("sweep.csv"))
        .with_context(|| format!("cannot read {}", dir.join("sweep.csv").display()))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    // Swept keys are dotted scene keys; the summary's are plain names.
    if header.iter().filter(|h| h.contains('.')).count() != 1 || !header[0].contains('.') {
        return Ok(vec![]);
    }
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    let column = |name: &str| -> Option<Vec<f64>> {
        let k = header.iter().position(|h| *h == name)?;
        rows.iter().map(|r| r.get(k)?.parse().ok()).collect()
    };
    let Some(x) = column(header[0]) else {
        return Ok(vec![]);
    };
    if x.is_empty() {
        return Ok(vec![]);
    }
    let mut order: Vec<usize> = (0..x.len()).collect();
    order.sort_by(|&a, &b| x[a].total_cmp(&x[b]));
    let (lo, hi) = (x[order[0]], x[order[order.len() - 1]]);
    let log = lo > 0.0 && hi >= 100.0 * lo;
    let metrics: Vec<(&str, &str, Vec<f64>)> = [
        ("‖f_h‖, mean", "[N]", "human_force_mean_N"),
        ("‖p_h − p_h,d‖, mean", "[m]", "human_target_distance_mean_m"),
        (
            "robots' effort ‖[τ_1; …; τ_N]‖, mean",
            "[N·m, N]",
            "control_norm_mean",
        ),
        ("‖p̈_v‖, mean", "[m/s²]", "virtual_acceleration_mean_mps2"),
        ("‖ṗ_h‖, mean", "[m/s]", "object_speed_mean_mps"),
        ("‖u_v‖, mean", "[N]", "virtual_input_norm_mean"),
    ]
    .into_iter()
    .filter_map(|(title, unit, key)| Some((title, unit, column(key)?)))
    .collect();
    if metrics.is_empty() {
        return Ok(vec![]);
    }
    let path = out.join("sweep_trends.png");
    {
        let root = BitMapBackend::new(&path, (1100, 330 * metrics.len().div_ceil(2) as u32))
            .into_drawing_area();
        root.fill(&WHITE)?;
        let areas = root.split_evenly((metrics.len().div_ceil(2), 2));
        let tx = |v: f64| if log { v.log10() } else { v };
        for ((title, unit, y), area) in metrics.iter().zip(&areas) {
            let pts: Vec<(f64, f64)> = order.iter().map(|&k| (tx(x[k]), y[k])).collect();
            let (ylo, yhi) = pts
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
                    (a.min(p.1), b.max(p.1))
                });
            let pad = ((yhi - ylo) * 0.1).max(1e-9);
            let (xlo, xhi) = (tx(lo), tx(hi));
            let xpad = ((xhi - xlo) * 0.05).max(1e-9);
            let mut chart = ChartBuilder::on(area)
                .caption(*title, ("dejavu", 16))
                .margin(8)
                .x_label_area_size(32)
                .y_label_area_size(60)
                .build_cartesian_2d((xlo - xpad)..(xhi + xpad), (ylo - pad)..(yhi + pad))?;
            let x_desc = if log {
                format!("log₁₀ {}", header[0])
            } else {
                header[0].to_owned()
            };
            chart
                .configure_mesh()
                .x_desc(x_desc)
                .y_desc(*unit)
                .label_style(("dejavu", 12))
                .draw()?;
            chart.draw_series(LineSeries::new(pts.clone(), PALETTE[0].stroke_width(2)))?;
            chart.draw_series(pts.iter().map(|p| Circle::new(*p, 4, PALETTE[0].filled())))?;
        }
        root.present()?;
    }
    Ok(vec![path])
}

/// ‖p_v − p_o‖ of Σ_h per tick [m], as the summary's `tracking_error_pos_*` measure it: the
/// leader's x_v of tick k against the object its sensors saw, which is the object recorded at
/// tick k − 1 (a row records the object after its tick's physics step; pairing x_v with its own
/// row adds one tick of motion, up to 2.7 mm on the paper's circle). The first tick is paired
/// with itself.
pub fn tracking_error(t: &Table) -> Option<Vec<f64>> {
    let axes = |base: &str| -> Option<[&[f64]; 3]> {
        Some([
            t.get(&names::axis(base, "x"))?,
            t.get(&names::axis(base, "y"))?,
            t.get(&names::axis(base, "z"))?,
        ])
    };
    let (v, o) = (axes(names::LEADER_X_V)?, axes(names::HUMAN_POSITION)?);
    Some(
        (0..v[0].len())
            .map(|k| {
                let seen = k.saturating_sub(1);
                (0..3)
                    .map(|a| (v[a][k] - o[a][seen]).powi(2))
                    .sum::<f64>()
                    .sqrt()
            })
            .collect(),
    )
}

/// ‖[v_1; …; v_N]‖ of a per-robot norm `plots/robot_i/<what>`, per tick.
fn stacked_norm(t: &Table, what: &str) -> Option<Vec<f64>> {
    let len = t.get("time_s")?.len();
    let cols: Vec<&[f64]> = (1..=robots(t))
        .filter_map(|r| t.get(&names::robot(r, what)))
        .collect();
    Some(
        (0..len)
            .map(|k| cols.iter().map(|c| c[k] * c[k]).sum::<f64>().sqrt())
            .collect(),
    )
}

/// `comanip baselines`' `baselines.png`: one line per law (its run at `seed`) in four panels,
/// the figures of its table over time: log₁₀ ‖h_int‖ and log₁₀ of the tracking error
/// ‖p_v − p_o‖ of Σ_h (the laws differ by orders of magnitude), the human force and the
/// robots' effort.
pub fn baselines_figure(path: &Path, runs: &[(String, Table)], seed: u64) -> anyhow::Result<()> {
    plotters::style::register_font("dejavu", FontStyle::Normal, FONT)
        .map_err(|_| anyhow::anyhow!("the embedded font does not load"))?;
    type Signal = fn(&Table) -> Option<Vec<f64>>;
    let panels: [(&str, &str, Signal); 4] = [
        ("log₁₀ ‖h_int − h_int^d‖", "[log₁₀ N]", |t| {
            let h = stacked_norm(t, per_robot::INTERNAL_WRENCH)?;
            Some(h.iter().map(|v| v.max(1e-6).log10()).collect())
        }),
        (
            "log₁₀ tracking ‖p_v − p_o‖ of Σ_h",
            "[log₁₀ mm]",
            |t| {
                let e = tracking_error(t)?;
                Some(e.iter().map(|v| v.max(1e-9).log10() + 3.0).collect())
            },
        ),
        ("human force ‖f_h‖", "[N]", |t| {
            norm3(t, names::HUMAN_FORCE)
        }),
        (
            "robots' effort ‖u‖ = ‖[τ_1; …; τ_N]‖",
            "[N·m, N]",
            |t| stacked_norm(t, per_robot::TORQUE_NORM),
        ),
    ];
    let root = BitMapBackend::new(path, (1100, 760)).into_drawing_area();
    root.fill(&WHITE)?;
    let areas = root.split_evenly((2, 2));
    let span = runs
        .iter()
        .filter_map(|(_, t)| Some((*t.get("time_s")?.first()?, *t.get("time_s")?.last()?)))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), (lo, hi)| {
            (a.min(lo), b.max(hi))
        });
    for ((title, unit, signal), area) in panels.iter().zip(&areas) {
        let lines: Vec<Line> = runs
            .iter()
            .enumerate()
            .filter_map(|(k, (law, t))| {
                Some(Line {
                    label: law.clone(),
                    t: t.get("time_s")?,
                    v: signal(t)?,
                    color: PALETTE[k % 6],
                    dashed: false,
                })
            })
            .collect();
        panel(
            area,
            &format!("{title}, seed {seed}"),
            unit,
            &lines,
            span,
            None,
        )?;
    }
    root.present()?;
    Ok(())
}

/// `comanip report`: a run directory (metrics.csv) or a sweep directory (sweep.csv).
pub fn report(dir: &Path, out: Option<&Path>) -> anyhow::Result<Vec<PathBuf>> {
    plotters::style::register_font("dejavu", FontStyle::Normal, FONT)
        .map_err(|_| anyhow::anyhow!("the embedded font does not load"))?;
    let out = out.map_or_else(|| dir.join("figures"), Path::to_path_buf);
    if dir.join("sweep.csv").exists() {
        report_sweep(dir, &out)
    } else if dir.join("metrics.csv").exists() {
        report_run(dir, &out)
    } else {
        bail!(
            "{}: neither a run (metrics.csv) nor a sweep (sweep.csv)",
            dir.display()
        )
    }
}

/// Per graph family, (N, worst h_int [N], worst tracking [m]).
pub type FamilySeries = Vec<(String, Vec<(usize, f64, f64)>)>;

/// `comanip matrix`'s `matrix.png`: per graph family, the worst seed's internal-wrench error
/// (with the limit 2·√(N/3) dashed) and tracking error (limit 5 mm dashed) against N.
pub fn matrix_figure(path: &Path, series: &FamilySeries) -> anyhow::Result<()> {
    plotters::style::register_font("dejavu", FontStyle::Normal, FONT)
        .map_err(|_| anyhow::anyhow!("the embedded font does not load"))?;
    let sizes: Vec<usize> = series
        .iter()
        .flat_map(|(_, s)| s.iter().map(|p| p.0))
        .collect();
    let (lo, hi) = (
        sizes.iter().copied().min().unwrap_or(2) as f64,
        sizes.iter().copied().max().unwrap_or(12) as f64,
    );
    let root = BitMapBackend::new(path, (1100, 420)).into_drawing_area();
    root.fill(&WHITE)?;
    let areas = root.split_evenly((1, 2));
    type Pick = fn(&(usize, f64, f64)) -> f64;
    type Limit = fn(f64) -> f64;
    let panels: [(&str, &str, Pick, Limit); 2] = [
        (
            "‖h_int − h_int^d‖, last second, worst seed",
            "[N]",
            |p| p.1,
            |n| 2.0 * (n / 3.0).sqrt(),
        ),
        (
            "tracking ‖p − p_v‖, last second, worst seed",
            "[mm]",
            |p| p.2 * 1e3,
            |_| 5.0,
        ),
    ];
    for ((title, unit, pick, limit), area) in panels.iter().zip(&areas) {
        let top = series
            .iter()
            .flat_map(|(_, s)| s.iter().map(pick))
            .fold(limit(hi), f64::max)
            * 1.1;
        let mut chart = ChartBuilder::on(area)
            .caption(*title, ("dejavu", 16))
            .margin(8)
            .x_label_area_size(32)
            .y_label_area_size(60)
            .build_cartesian_2d((lo - 0.5)..(hi + 0.5), 0.0..top)?;
        chart
            .configure_mesh()
            .x_desc("N (robots)")
            .x_label_formatter(&|x| format!("{x:.0}"))
            .y_desc(*unit)
            .label_style(("dejavu", 12))
            .draw()?;
        for (k, (family, s)) in series.iter().enumerate() {
            let c = PALETTE[k % PALETTE.len()];
            let pts: Vec<(f64, f64)> = s.iter().map(|p| (p.0 as f64, pick(p))).collect();
            chart
                .draw_series(LineSeries::new(pts.clone(), c.stroke_width(2)))?
                .label(family.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 16, y)], c.stroke_width(2))
                });
            chart.draw_series(pts.iter().map(|p| Circle::new(*p, 4, c.filled())))?;
        }
        let bound: Vec<(f64, f64)> = (0..=40)
            .map(|i| lo + (hi - lo) * i as f64 / 40.0)
            .map(|n| (n, limit(n)))
            .collect();
        chart
            .draw_series(DashedLineSeries::new(bound, 6, 4, BLACK.stroke_width(1)))?
            .label("limit")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], BLACK.stroke_width(1)));
        legend(&mut chart)?;
    }
    root.present()?;
    Ok(())
}
