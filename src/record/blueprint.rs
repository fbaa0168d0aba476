//! The viewer's layout (issue 17): which series each plot shows, their legend names and
//! colours, and the Fig. 7 axis ranges. Every plot has one unit (its title says which): a
//! view never puts metres beside newtons, so small signals (grasp separation ~1e-6 m) get
//! their own axis. Views of the same kind share a tab group (motion of the object and the
//! hand; forces and their estimates, Fig. 9; the grasps and the object's Newton–Euler
//! residual; Fig. 8; Fig. 7), so the column stays readable.
//!
//! [`layout`] is plain data (tested: one unit per view, no combining marks, colours
//! distinct); [`send`] turns it into a Rerun blueprint.

use rerun::external::re_sdk_types::blueprint::archetypes::{PlotLegend, ScalarAxis};
use rerun::external::re_sdk_types::components::Range1D;
use rerun::{Color, RecordingStream};

use super::names::{self as n, per_robot as pr};

/// One series of a plot: its entity (a `plots/…` signal), the name in the legend, its
/// colour (a robot's colour in per-robot comparisons, else its axis's) and line width
/// (estimates drawn wider than the truth they are compared with).
#[derive(Clone, Debug)]
pub struct Series {
    pub entity: String,
    pub name: String,
    pub color: Option<Color>,
    pub width: Option<f32>,
}

/// Colours of the x, y and z components in single-robot plots.
const AXIS_COLORS: [(u8, u8, u8); 3] = [(235, 95, 75), (70, 190, 175), (200, 200, 90)];

fn axis_color(axis: usize) -> Color {
    let (r, g, b) = AXIS_COLORS[axis % 3];
    Color::from_rgb(r, g, b)
}

/// One time-series view: a title ending in its unit, the unit alone, its series and, where
/// the start-up transient would squeeze the useful range, a fixed y range.
#[derive(Clone, Debug)]
pub struct Plot {
    pub title: String,
    pub unit: &'static str,
    pub series: Vec<Series>,
    pub y_range: Option<(f64, f64)>,
}

/// The right-hand column: tab groups of plots, top to bottom.
#[derive(Clone, Debug)]
pub struct Layout {
    pub team_title: String,
    pub groups: Vec<Vec<Plot>>,
}

/// Robot `i`'s colour (0-based): the leader blue, the others from a palette of distinct hues
/// without blue, in order. The 3D view and every per-robot plot use it.
pub fn robot_color(i: usize, leader: usize) -> Color {
    const FOLLOWERS: [(u8, u8, u8); 8] = [
        (230, 120, 40),
        (60, 170, 90),
        (150, 90, 200),
        (200, 60, 60),
        (140, 100, 60),
        (220, 100, 170),
        (160, 160, 50),
        (40, 160, 160),
    ];
    if i == leader {
        return Color::from_rgb(60, 110, 220);
    }
    let k = if i < leader { i } else { i - 1 };
    let (r, g, b) = FOLLOWERS[k % FOLLOWERS.len()];
    Color::from_rgb(r, g, b)
}

/// The y range of the Fig. 9 plot [N]: the observer's start-up peak (the `max` column of
/// docs/study.md's table) would flatten the error's convergence into the 1.5 N band.
const FIG9_RANGE_N: (f64, f64) = (0.0, 10.0);

/// "robot 2" or "robot 1 (leader)" (0-based `i`).
pub fn robot_label(i: usize, leader: usize) -> String {
    if i == leader {
        format!("robot {} (leader)", i + 1)
    } else {
        format!("robot {}", i + 1)
    }
}

fn s(entity: String, name: impl Into<String>) -> Series {
    Series {
        entity,
        name: name.into(),
        color: None,
        width: None,
    }
}

/// Component `axis` (0 = x) of a vector signal, in its axis colour, `width` wide.
fn axis_series(entity: String, name: String, axis: usize, width: f32) -> Series {
    Series {
        color: Some(axis_color(axis)),
        width: Some(width),
        ..s(entity, name)
    }
}

fn plot(title: &str, unit: &'static str, series: Vec<Series>) -> Plot {
    Plot {
        title: format!("{title} [{unit}]"),
        unit,
        series,
        y_range: None,
    }
}

/// Per axis, a wide series beside a thin one it is compared with (an estimate and its
/// truth): `(entity, legend name)` of each for component `c` (x, y, z or fx, fy, fz).
fn pairs(
    components: [&str; 3],
    wide: impl Fn(&str) -> (String, String),
    thin: impl Fn(&str) -> (String, String),
) -> Vec<Series> {
    components
        .iter()
        .enumerate()
        .flat_map(|(k, c)| {
            let (we, wn) = wide(c);
            let (te, tn) = thin(c);
            [axis_series(we, wn, k, 2.5), axis_series(te, tn, k, 1.0)]
        })
        .collect()
}

fn xyz(base: &str, what: &str) -> Vec<Series> {
    ["x", "y", "z"]
        .iter()
        .enumerate()
        .map(|(k, a)| axis_series(format!("{base}/{a}"), format!("{what} {a}"), k, 1.5))
        .collect()
}

/// The same signal of every robot, each in its colour, named "robot k" / "robot k (leader)".
fn per_robot(n: usize, leader: usize, signal: &str) -> Vec<Series> {
    (0..n)
        .map(|i| Series {
            entity: n::robot(i + 1, signal),
            name: robot_label(i, leader),
            color: Some(robot_color(i, leader)),
            width: Some(1.5),
        })
        .collect()
}

/// A y range that shows `lo..hi` (the true values over the run) with a margin of a third of
/// the span (at least 10 % of the largest magnitude), so the estimates' start-up transient
/// (k̂ swings far outside the true range before I_c rises) does not squeeze the figure.
pub fn padded_range(lo: f64, hi: f64) -> (f64, f64) {
    let margin = ((hi - lo) / 3.0)
        .max(0.1 * lo.abs().max(hi.abs()))
        .max(1e-6);
    (lo - margin, hi + margin)
}

/// Motion: the object's position, velocity and angular velocity, the human's force and hand.
fn motion_plots() -> Vec<Plot> {
    vec![
        plot(
            "object position",
            "m",
            xyz(n::OBJECT_POSITION, "p_o")
                .into_iter()
                .chain([s(n::OBJECT_DISPLACEMENT.into(), "distance from start")])
                .collect(),
        ),
        plot("object velocity", "m/s", xyz(n::OBJECT_VELOCITY, "v_o")),
        plot(
            "object angular velocity",
            "rad/s",
            xyz(n::OBJECT_ANGULAR_VELOCITY, "w_o"),
        ),
        plot("human force", "N", xyz(n::HUMAN_FORCE, "f_h")),
        plot("human hand position", "m", xyz(n::HUMAN_POSITION, "p_h")),
    ]
}

/// Forces: the human-wrench estimate's error (Fig. 9) and the internal wrench of every robot,
/// the leader's grasp wrench beside its estimate.
fn force_plots(n: usize, leader: usize) -> Vec<Plot> {
    let lr = leader + 1;
    let lead = robot_label(leader, leader);
    let every_robot = |title: &str, unit, signal| plot(title, unit, per_robot(n, leader, signal));
    vec![
        Plot {
            y_range: Some(FIG9_RANGE_N),
            ..every_robot(
                "human wrench estimate error, every robot (Fig. 9; axis 0-10 N, the start-up peak clipped)",
                "N",
                pr::HUMAN_WRENCH_EST_ERROR,
            )
        },
        every_robot("internal wrench, every robot", "N", pr::INTERNAL_WRENCH),
        plot(
            &format!("{lead}: grasp force and human force estimate"),
            "N",
            pairs(
                ["fx", "fy", "fz"],
                |c| {
                    (
                        n::axis(&n::robot(lr, pr::GRASP_WRENCH), c),
                        format!("grasp {c}"),
                    )
                },
                |c| {
                    (
                        n::axis(&n::robot(lr, pr::HUMAN_WRENCH_EST), c),
                        format!("h_h estimate {c}"),
                    )
                },
            ),
        ),
        plot(
            &format!("{lead}: grasp moment and torque norm"),
            "N·m",
            ["mx", "my", "mz"]
                .iter()
                .enumerate()
                .map(|(k, c)| {
                    axis_series(
                        n::axis(&n::robot(lr, pr::GRASP_WRENCH), c),
                        format!("grasp {c}"),
                        k,
                        1.5,
                    )
                })
                .chain([s(n::robot(lr, pr::TORQUE_NORM), "|tau|")])
                .collect(),
        ),
    ]
}

/// The grasps' separation and rotation, every robot, and the object's Newton–Euler residual.
fn grasp_plots(n: usize, leader: usize) -> Vec<Plot> {
    let every_robot = |title: &str, unit, signal| plot(title, unit, per_robot(n, leader, signal));
    vec![
        every_robot("grasp separation, every robot", "m", pr::GRASP_SEPARATION),
        every_robot("grasp rotation, every robot", "rad", pr::GRASP_ROTATION),
        plot(
            "Newton–Euler residual on the object, force",
            "N",
            vec![s(n::NEWTON_FORCE.into(), "force")],
        ),
        plot(
            "Newton–Euler residual on the object, moment",
            "N·m",
            vec![s(n::NEWTON_MOMENT.into(), "moment")],
        ),
    ]
}

/// Fig. 8: x_v against x_r,d.
fn fig8_plot() -> Plot {
    plot(
        "x_v and x_r,d (Fig. 8)",
        "m",
        pairs(
            ["x", "y", "z"],
            |a| (n::axis(n::LEADER_X_V, a), format!("x_v {a}")),
            |a| (n::axis(n::LEADER_X_RD, a), format!("x_r,d {a}")),
        ),
    )
}

/// Fig. 7: π̂_h against π_h, one plot per unit, each with its y range from the truth.
fn fig7_plots(pi_true_range: Option<[(f64, f64); 3]>) -> Vec<Plot> {
    const GROUPS: [(&str, &str, &str); 3] = [
        ("d", "damping d_h", "N·s/m"),
        ("k", "stiffness k_h", "N/m"),
        ("kp", "K_h p_h,d", "N"),
    ];
    GROUPS
        .iter()
        .enumerate()
        .map(|(g, (key, what, unit))| {
            let series = pairs(
                ["x", "y", "z"],
                |a| {
                    (
                        n::axis(n::LEADER_PI_HAT, &format!("{key}_{a}")),
                        format!("{key}_{a} estimate"),
                    )
                },
                |a| {
                    (
                        n::axis(n::LEADER_PI_TRUE, &format!("{key}_{a}")),
                        format!("{key}_{a} true"),
                    )
                },
            );
            let mut p = plot(&format!("{what}: estimate and true (Fig. 7)"), unit, series);
            p.y_range = pi_true_range.map(|r| padded_range(r[g].0, r[g].1));
            p
        })
        .collect()
}

/// The layout for `n` robots (`leader` 0-based). `pi_true_range` gives, per group of π_h
/// (d, k, K p_h,d), the true values' (min, max) over the run; `None` without a leader layer.
pub fn layout(
    scalar_names: &[String],
    n: usize,
    leader: usize,
    pi_true_range: Option<[(f64, f64); 3]>,
) -> Layout {
    let has = |e: &str| scalar_names.iter().any(|x| x == e);
    let mut groups = vec![
        motion_plots(),
        force_plots(n, leader),
        grasp_plots(n, leader),
    ];
    if has(&n::axis(n::LEADER_X_V, "x")) {
        groups.push(vec![fig8_plot()]);
        groups.push(fig7_plots(pi_true_range));
    }
    // Keep only what this run records (a scene without a human estimator, say).
    for g in &mut groups {
        for p in g.iter_mut() {
            p.series.retain(|x| has(&x.entity));
        }
        g.retain(|p| !p.series.is_empty());
    }
    groups.retain(|g| !g.is_empty());
    Layout {
        team_title: format!("team: {} in blue", robot_label(leader, leader)),
        groups,
    }
}

/// Logs each series' legend name and colour (static `SeriesLines` on its entity).
pub fn log_series_styles(
    rec: &RecordingStream,
    layout: &Layout,
) -> rerun::RecordingStreamResult<()> {
    for g in &layout.groups {
        for p in g {
            for x in &p.series {
                let mut style = rerun::SeriesLines::new().with_names([x.name.as_str()]);
                if let Some(c) = x.color {
                    style = style.with_colors([c]);
                }
                if let Some(w) = x.width {
                    style = style.with_widths([w]);
                }
                rec.log_static(x.entity.as_str(), &style)?;
            }
        }
    }
    Ok(())
}

/// The layout as a Rerun blueprint, and each plot's view path with its y range (the
/// properties the Rust view API cannot set).
#[allow(clippy::type_complexity)]
fn blueprint(
    layout: &Layout,
) -> (
    rerun::blueprint::Blueprint,
    Vec<(String, Option<(f64, f64)>)>,
) {
    use rerun::blueprint::{
        Blueprint, BlueprintPanel, ContainerLike, Horizontal, SelectionPanel, Spatial3DView, Tabs,
        TimePanel, TimeSeriesView, Vertical, components::PanelState,
    };
    let mut properties: Vec<(String, Option<(f64, f64)>)> = vec![];
    let mut column = vec![];
    for g in &layout.groups {
        let mut tabs = vec![];
        for p in g {
            let view: ContainerLike = TimeSeriesView::new(p.title.as_str())
                .with_origin("plots")
                .with_contents(p.series.iter().map(|x| format!("+ /{}", x.entity)))
                .into();
            if let ContainerLike::View(v) = &view {
                properties.push((v.blueprint_path().to_string(), p.y_range));
            }
            tabs.push(view);
        }
        column.push(if tabs.len() == 1 {
            tabs.remove(0)
        } else {
            Tabs::new(tabs).into()
        });
    }
    let blueprint = Blueprint::new(
        Horizontal::new([
            Spatial3DView::new(layout.team_title.as_str())
                .with_origin("world")
                .into(),
            Vertical::new(column).into(),
        ])
        .with_column_shares([0.5, 0.5]),
    )
    // The plots get the room: the blueprint tree and the selection start collapsed, the time
    // panel shows its play bar.
    .with_blueprint_panel(BlueprintPanel::from_state(PanelState::Collapsed))
    .with_selection_panel(SelectionPanel::from_state(PanelState::Collapsed))
    .with_time_panel(TimePanel::new().with_state(PanelState::Collapsed));
    (blueprint, properties)
}

/// Sends the layout as the recording's blueprint: the 3D view left, the tab groups right.
///
/// NOTE: rerun 0.36's Rust `TimeSeriesView` has no setter for its y axis or legend (the
/// Python SDK has), so the blueprint is sent by hand: its messages are taken from a memory
/// sink, and the views' `ScalarAxis`/`PlotLegend` properties are logged into the same
/// blueprint store (same store id, `view/{id}/{property}`, as the SDK itself does for the
/// properties it exposes) before the activation command.
pub fn send(rec: &RecordingStream, layout: &Layout) -> Result<(), Box<dyn std::error::Error>> {
    use rerun::blueprint::BlueprintActivation;
    use rerun::log::LogMsg;
    let (blueprint, properties) = blueprint(layout);
    let (mem, storage) = rerun::RecordingStreamBuilder::new("comanip")
        .send_properties(false)
        .memory()?;
    blueprint.send(
        &mem,
        BlueprintActivation {
            make_active: true,
            make_default: true,
        },
    )?;
    mem.flush_blocking()?;
    let msgs: Vec<LogMsg> = storage
        .take()
        .into_iter()
        .filter(|m| m.store_id().kind() == rerun::StoreKind::Blueprint)
        .collect();
    let Some(store) = msgs.first().map(|m| m.store_id().clone()) else {
        return Ok(());
    };
    let (props, props_storage) = rerun::RecordingStreamBuilder::new(store.application_id().clone())
        .recording_id(store.recording_id().clone())
        .blueprint()
        .send_properties(false)
        .memory()?;
    props.set_time_sequence("blueprint", 0);
    for (path, range) in &properties {
        props.log(
            format!("{path}/PlotLegend"),
            &PlotLegend::new().with_corner(rerun::blueprint::components::Corner2D::LeftTop),
        )?;
        if let Some((lo, hi)) = range {
            props.log(
                format!("{path}/ScalarAxis"),
                &ScalarAxis::new().with_range(Range1D::new(*lo, *hi)),
            )?;
        }
    }
    props.flush_blocking()?;
    let extra: Vec<LogMsg> = props_storage
        .take()
        .into_iter()
        .filter(|m| matches!(m, LogMsg::ArrowMsg(..)))
        .collect();
    let (activation, body): (Vec<LogMsg>, Vec<LogMsg>) = msgs
        .into_iter()
        .partition(|m| matches!(m, LogMsg::BlueprintActivationCommand(..)));
    for m in body.into_iter().chain(extra).chain(activation) {
        rec.record_msg(m);
    }
    Ok(())
}
