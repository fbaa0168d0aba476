//! The `.rrd` file for the Rerun viewer (docs/architecture.md, "Recording", measured on rerun
//! 0.36.3).
//!
//! Timeline `sim_time`. Scalars (`plots/…`) every tick and 3D entities (`world/…`) at the
//! scene's rate are buffered and written with `send_columns` once per simulated second:
//! row-wise logging is an order of magnitude slower and stamps rows with the wall clock.
//! [`RrdWriter::finish`] must run (it does on errors and Ctrl-C too) so the file has its footer.

use std::path::Path;

use rerun::{
    Arrows3D, Boxes3D, Color, Cylinders3D, Ellipsoids3D, Points3D, Quaternion, RecordingStream,
    Scalars, TimeColumn, Transform3D,
};

use super::Live;
use super::blueprint::{self, robot_color};
use crate::math::{Iso3, Vec3};
use crate::model::Shape;
use crate::world::World;

#[derive(Debug, thiserror::Error)]
#[error("recording {path}: {message}")]
pub struct RecordError {
    pub path: String,
    pub message: String,
}

/// Scale of the force arrows [m/N].
const ARROW_M_PER_N: f32 = 0.01;

struct Pose32 {
    t: [f32; 3],
    q: [f32; 4],
}

fn pose32(x: &Iso3) -> Pose32 {
    let t = x.translation.vector;
    let q = x.rotation;
    Pose32 {
        t: [t.x as f32, t.y as f32, t.z as f32],
        q: [q.i as f32, q.j as f32, q.k as f32, q.w as f32],
    }
}

fn f32x3(v: &Vec3) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

fn transform(x: &Iso3) -> Transform3D {
    let p = pose32(x);
    Transform3D::from_translation(p.t).with_quaternion(Quaternion::from_xyzw(p.q))
}

/// What one 3D frame of the recording shows, taken from the world on the tick thread (the
/// writer may run on its own).
#[derive(Clone, Debug)]
pub struct Frame {
    /// Per robot: q (n) and its links' world poses (model order).
    pub joints: Vec<nalgebra::DVector<f64>>,
    pub links: Vec<Vec<Iso3>>,
    pub object: Iso3,
    /// Σ_h and the human force on it, world [m, N].
    pub human_point: Vec3,
    pub human_force: Vec3,
    /// Per grasp: the object-side grasp point [m] and the grasp's force on the object [N].
    pub grasps: Vec<(Vec3, Vec3)>,
}

impl Frame {
    pub fn of(world: &World) -> Frame {
        let n = world.robots();
        let f = world.state().human_wrench;
        Frame {
            joints: world.state().chain.q.clone(),
            links: (0..n).map(|i| world.link_poses(i)).collect(),
            object: world.object_pose(),
            human_point: world.human_point().0,
            human_force: Vec3::new(f[0], f[1], f[2]),
            grasps: world
                .state()
                .grasp_wrenches
                .iter()
                .zip(world.grasp_points_world())
                .map(|(h, p)| (p, Vec3::new(h[0], h[1], h[2])))
                .collect(),
        }
    }
}

pub struct RrdWriter {
    rec: RecordingStream,
    path: String,
    dt_ns: i64,
    scalar_names: Vec<String>,
    scalar_ticks: Vec<i64>,
    /// Per signal, buffered values since the last flush.
    scalar_values: Vec<Vec<f64>>,
    /// Entities with a time-varying transform: robots' links then the object.
    pose_entities: Vec<String>,
    frame_ticks: Vec<i64>,
    /// Per entity, buffered poses.
    poses: Vec<Vec<Pose32>>,
    /// Per frame: grasp force arrows (origin, vector), the human hand and force.
    grasp_arrows: Vec<Vec<([f32; 3], [f32; 3])>>,
    human: Vec<([f32; 3], [f32; 3])>,
    /// Per robot, per frame: q [m, rad] (f64, `state/robot_i/joint_positions`), so that a
    /// reader can check every link's recorded pose against the model's FK.
    joint_positions: Vec<Vec<f64>>,
}

fn err(path: &str, e: impl std::fmt::Display) -> RecordError {
    RecordError {
        path: path.to_owned(),
        message: e.to_string(),
    }
}

impl RrdWriter {
    /// `leader` is the leader's 0-based index (its colour and the per-robot views);
    /// `duration_s` the run's length (the Fig. 7 axis ranges come from the true π_h over it);
    /// with `live`, the same stream also goes to that viewer.
    pub fn create(
        path: &Path,
        world: &World,
        scalar_names: Vec<String>,
        leader: usize,
        duration_s: f64,
        live: Option<&Live>,
    ) -> Result<RrdWriter, RecordError> {
        let p = path.display().to_string();
        // NOTE: `enabled(true)`: RERUN=off in the environment must not silently drop the file.
        let builder = rerun::RecordingStreamBuilder::new("comanip").enabled(true);
        let rec = match live {
            None => builder.save(path).map_err(|e| err(&p, e))?,
            Some(live) => {
                let url = match live {
                    Live::Spawn => {
                        let spawned = rerun::spawn(&rerun::SpawnOptions::default())
                            .map_err(|e| err("the Rerun viewer (--viewer)", e))?;
                        format!("rerun+http://127.0.0.1:{}/proxy", spawned.port)
                    }
                    Live::Connect(url) => url.clone(),
                };
                let uri: rerun::external::re_uri::ProxyUri = url.parse().map_err(|e| {
                    err(
                        &url,
                        format!(
                            "not a viewer address ({e}); expected e.g. \
                             rerun+http://127.0.0.1:9876/proxy"
                        ),
                    )
                })?;
                let file = rerun::sink::FileSink::new(path).map_err(|e| err(&p, e))?;
                builder
                    .set_sinks((file, rerun::sink::GrpcSink::new(uri)))
                    .map_err(|e| err(&p, e))?
            }
        };
        let layout = blueprint::layout(
            &scalar_names,
            world.robots(),
            leader,
            Some(pi_true_range(world, duration_s)),
        );
        blueprint::send(&rec, &layout).map_err(|e| err(&p, e))?;
        blueprint::log_series_styles(&rec, &layout).map_err(|e| err(&p, e))?;
        let n_sig = scalar_names.len();
        let mut w = RrdWriter {
            rec,
            path: p,
            dt_ns: (world.model().dt * 1e9).round() as i64,
            scalar_names,
            scalar_ticks: vec![],
            scalar_values: vec![vec![]; n_sig],
            pose_entities: vec![],
            frame_ticks: vec![],
            poses: vec![],
            grasp_arrows: vec![],
            human: vec![],
            joint_positions: vec![vec![]; world.robots()],
        };
        w.log_static(world, leader)?;
        Ok(w)
    }

    fn log_static(&mut self, world: &World, leader: usize) -> Result<(), RecordError> {
        let rec = &self.rec;
        let path = self.path.clone();
        rec.log_static("world", &rerun::ViewCoordinates::RIGHT_HAND_Z_UP())
            .map_err(|x| err(&path, x))?;
        for (i, x_wr) in world.model().team.placements.iter().enumerate() {
            let model = world.model().team.model(i);
            let base = format!("world/robot_{}", i + 1);
            rec.log_static(format!("{base}/root"), &transform(x_wr))
                .map_err(|x| err(&path, x))?;
            for b in &model.bodies {
                self.pose_entities.push(format!("{base}/{}", b.name));
            }
            let color = robot_color(i, leader);
            for (k, v) in model.visuals.iter().enumerate() {
                let parent = v.body.map_or(format!("{base}/root"), |b| {
                    format!("{base}/{}", model.bodies[b].name)
                });
                let path = format!("{parent}/visual_{k}");
                let mut placed = transform(&v.x_bv);
                if let Shape::Mesh { scale, .. } = &v.shape {
                    placed = placed.with_scale(scale.map(|s| s as f32));
                }
                rec.log_static(path.as_str(), &placed)
                    .map_err(|x| err(&path, x))?;
                match &v.shape {
                    Shape::Box { size } => rec.log_static(
                        path.as_str(),
                        &Boxes3D::from_half_sizes([[
                            size[0] as f32 / 2.0,
                            size[1] as f32 / 2.0,
                            size[2] as f32 / 2.0,
                        ]])
                        .with_colors([color]),
                    ),
                    Shape::Cylinder { radius, length } => rec.log_static(
                        path.as_str(),
                        &Cylinders3D::from_lengths_and_radii([*length as f32], [*radius as f32])
                            .with_colors([color]),
                    ),
                    Shape::Sphere { radius } => rec.log_static(
                        path.as_str(),
                        &Ellipsoids3D::from_radii([*radius as f32]).with_colors([color]),
                    ),
                    // Read when the model was loaded to exist; a file that vanished since is
                    // an error naming it, like any other write.
                    Shape::Mesh { path: file, .. } => {
                        let asset = rerun::Asset3D::from_file_path(file).map_err(|e| {
                            err(
                                &file.display().to_string(),
                                format!("cannot read the mesh: {e}"),
                            )
                        })?;
                        rec.log_static(path.as_str(), &asset.with_albedo_factor(color.0))
                    }
                }
                .map_err(|x| err(&path, x))?;
            }
        }
        self.pose_entities.push("world/object".into());
        self.poses = (0..self.pose_entities.len()).map(|_| vec![]).collect();
        // The object is a cylinder along its z; its radius and height from its inertia. Grey: the
        // robots' colours are theirs alone.
        let i = &world.model().team.object.inertia;
        let m = world.model().team.object.mass_kg;
        let r = (2.0 * i[(2, 2)] / m).sqrt();
        let h = (12.0 * i[(0, 0)] / m - 3.0 * r * r).max(0.0).sqrt();
        rec.log_static(
            "world/object/geom",
            &Cylinders3D::from_lengths_and_radii([h as f32], [r as f32])
                .with_colors([Color::from_rgb(175, 175, 175)]),
        )
        .map_err(|x| err(&path, x))?;
        Ok(())
    }

    /// Buffers this tick's scalar row.
    pub fn push_scalars(&mut self, tick: u64, values: &[f64]) {
        self.scalar_ticks.push(tick as i64);
        for (col, v) in self.scalar_values.iter_mut().zip(values) {
            col.push(*v);
        }
    }

    /// Buffers one 3D frame of the world.
    pub fn push_frame(&mut self, tick: u64, frame: &Frame) {
        self.frame_ticks.push(tick as i64);
        let mut k = 0;
        for (i, (q, links)) in frame.joints.iter().zip(&frame.links).enumerate() {
            self.joint_positions[i].extend(q.iter());
            for x in links {
                self.poses[k].push(pose32(x));
                k += 1;
            }
        }
        self.poses[k].push(pose32(&frame.object));
        let arrows = frame
            .grasps
            .iter()
            .map(|(p, f)| (f32x3(p), f32x3(&(f * ARROW_M_PER_N as f64))))
            .collect();
        self.grasp_arrows.push(arrows);
        self.human.push((
            f32x3(&frame.human_point),
            f32x3(&(frame.human_force * ARROW_M_PER_N as f64)),
        ));
    }

    fn times(&self, ticks: &[i64]) -> TimeColumn {
        TimeColumn::new_duration_nanos("sim_time", ticks.iter().map(|t| t * self.dt_ns))
    }

    /// Writes what is buffered.
    pub fn flush(&mut self) -> Result<(), RecordError> {
        let path = self.path.clone();
        if !self.scalar_ticks.is_empty() {
            for (name, col) in self.scalar_names.iter().zip(&self.scalar_values) {
                let cols = Scalars::new(col.iter().copied())
                    .columns_of_unit_batches()
                    .map_err(|x| err(&path, x))?;
                self.rec
                    .send_columns(name.as_str(), [self.times(&self.scalar_ticks)], cols)
                    .map_err(|x| err(&path, x))?;
            }
        }
        if !self.frame_ticks.is_empty() {
            for (name, poses) in self.pose_entities.iter().zip(&self.poses) {
                let tr = Transform3D::new()
                    .with_many_translation(poses.iter().map(|p| p.t))
                    .with_many_quaternion(poses.iter().map(|p| Quaternion::from_xyzw(p.q)));
                self.rec
                    .send_columns(
                        name.as_str(),
                        [self.times(&self.frame_ticks)],
                        tr.columns_of_unit_batches().map_err(|x| err(&path, x))?,
                    )
                    .map_err(|x| err(&path, x))?;
            }
            for (i, q) in self.joint_positions.iter().enumerate() {
                let per_frame = q.len() / self.frame_ticks.len();
                let cols = Scalars::new(q.iter().copied())
                    .columns(std::iter::repeat_n(per_frame, self.frame_ticks.len()))
                    .map_err(|x| err(&path, x))?;
                self.rec
                    .send_columns(
                        format!("state/robot_{}/joint_positions", i + 1),
                        [self.times(&self.frame_ticks)],
                        cols,
                    )
                    .map_err(|x| err(&path, x))?;
            }
            let n = self.grasp_arrows.first().map_or(0, Vec::len);
            let arrows = Arrows3D::from_vectors(self.grasp_arrows.iter().flatten().map(|a| a.1))
                .with_origins(self.grasp_arrows.iter().flatten().map(|a| a.0));
            let cols = arrows
                .columns(std::iter::repeat_n(n, self.frame_ticks.len()))
                .map_err(|x| err(&path, x))?;
            self.rec
                .send_columns("world/forces/grasp", [self.times(&self.frame_ticks)], cols)
                .map_err(|x| err(&path, x))?;
            let human = Arrows3D::from_vectors(self.human.iter().map(|a| a.1))
                .with_origins(self.human.iter().map(|a| a.0))
                .with_colors(std::iter::repeat_n(
                    Color::from_rgb(220, 40, 40),
                    self.human.len(),
                ));
            let cols = human.columns_of_unit_batches().map_err(|x| err(&path, x))?;
            self.rec
                .send_columns("world/forces/human", [self.times(&self.frame_ticks)], cols)
                .map_err(|x| err(&path, x))?;
            let hand = Points3D::new(self.human.iter().map(|a| a.0))
                .with_radii(std::iter::repeat_n(0.04, self.human.len()));
            let cols = hand.columns_of_unit_batches().map_err(|x| err(&path, x))?;
            self.rec
                .send_columns("world/human/hand", [self.times(&self.frame_ticks)], cols)
                .map_err(|x| err(&path, x))?;
        }
        self.scalar_ticks.clear();
        self.scalar_values.iter_mut().for_each(Vec::clear);
        self.frame_ticks.clear();
        self.poses.iter_mut().for_each(Vec::clear);
        self.grasp_arrows.clear();
        self.human.clear();
        self.joint_positions.iter_mut().for_each(Vec::clear);
        Ok(())
    }

    /// Flushes and closes the file (writes its footer).
    pub fn finish(mut self) -> Result<(), RecordError> {
        let flushed = self.flush();
        let closed = self.rec.flush_blocking().map_err(|x| err(&self.path, x));
        drop(self.rec);
        flushed.and(closed)
    }
}

/// Per group of π_h = [d; k; K p_h,d], the true values' (min, max) over `[0, duration_s]`
/// (sampled every 10 ms: the schedules are piecewise linear in time).
fn pi_true_range(world: &World, duration_s: f64) -> [(f64, f64); 3] {
    let mut r = [(f64::INFINITY, f64::NEG_INFINITY); 3];
    let steps = (duration_s / 0.01).ceil().max(1.0) as usize;
    for k in 0..=steps {
        let pi = world
            .model()
            .human
            .parameters(duration_s * k as f64 / steps as f64);
        for (g, range) in r.iter_mut().enumerate() {
            for v in &pi[3 * g..3 * g + 3] {
                range.0 = range.0.min(*v);
                range.1 = range.1.max(*v);
            }
        }
    }
    r
}
