//! Forward kinematics, geometric Jacobians and the bias acceleration J̇q̇.
//!
//! Everything is in the world frame: the robot's root sits at `x_wr` (its placement).
//! Point Jacobians map q̇ to `[linear velocity of the point; angular velocity]`.
//! Internally velocities of bodies are Plücker `[ω; v_O]` about the world origin, which keeps
//! the recursions to one line each (Featherstone, *Rigid Body Dynamics Algorithms*, ch. 2–3).

use nalgebra::DMatrix;

use super::{JointKind, Model};
use crate::math::{Iso3, Quat, Vec3, Vec6, bottom, motion_cross_times, stack, top};

/// Kinematic state of one robot at (q, q̇, q̈): Pinocchio's `Data` for the kinematic pass.
#[derive(Clone, Debug)]
pub struct Kinematics {
    /// Root placement (world ← root).
    pub x_wr: Iso3,
    /// World pose of every body frame (world ← body), n.
    pub x_wb: Vec<Iso3>,
    /// Plücker motion subspace of every joint, world frame `[ω; v_O]`, n.
    pub s: Vec<Vec6>,
    /// Plücker velocity of every body, world `[rad/s; m/s]`, n.
    pub v: Vec<Vec6>,
    /// Ṡ_i = v_i × S_i, each joint's motion subspace's rate, world, n.
    pub s_dot: Vec<Vec6>,
    /// Plücker (spatial) acceleration of every body, world, without gravity, n.
    pub a: Vec<Vec6>,
}

/// World poses of the bodies at configuration `q` (n).
pub fn body_poses(model: &Model, x_wr: &Iso3, q: &[f64]) -> Vec<Iso3> {
    let mut x = Vec::with_capacity(model.ndof());
    body_poses_into(model, x_wr, q, &mut x);
    x
}

/// [`body_poses`] into `x` (cleared; no allocation once it has the capacity).
fn body_poses_into(model: &Model, x_wr: &Iso3, q: &[f64], x: &mut Vec<Iso3>) {
    x.clear();
    for (i, j) in model.joints.iter().enumerate() {
        let joint_frame = j.parent.map_or(*x_wr, |p| x[p]) * j.x_pj;
        // The joint's motion composed without a general isometry product: a revolute one only
        // turns the frame (the unit quaternion [cos(q/2); sin(q/2) axis], the axis being
        // unit), a prismatic one only moves its origin.
        let (t, r) = (joint_frame.translation.vector, joint_frame.rotation);
        x.push(match j.kind {
            JointKind::Revolute => {
                let (sin, cos) = (0.5 * q[i]).sin_cos();
                let turn = nalgebra::Quaternion::from_parts(cos, j.axis * sin);
                Iso3::from_parts(t.into(), r * Quat::new_unchecked(turn))
            }
            JointKind::Prismatic => Iso3::from_parts((t + r * (j.axis * q[i])).into(), r),
        });
    }
}

/// Plücker motion subspace of joint `i` given the world pose of its body.
fn subspace(model: &Model, i: usize, x_wb: &Iso3) -> Vec6 {
    let a = x_wb.rotation * model.joints[i].axis;
    match model.joints[i].kind {
        JointKind::Revolute => stack(&a, &x_wb.translation.vector.cross(&a)),
        JointKind::Prismatic => stack(&Vec3::zeros(), &a),
    }
}

impl Kinematics {
    /// Full forward pass at (q, q̇, q̈).
    pub fn new(model: &Model, x_wr: &Iso3, q: &[f64], qd: &[f64], qdd: &[f64]) -> Self {
        let mut k = Kinematics::empty(model.ndof());
        k.update(model, x_wr, q, qd, Some(qdd));
        k
    }

    /// A pass with room for `n` bodies and nothing in it yet (fill it with
    /// [`Kinematics::update`]).
    pub fn empty(n: usize) -> Self {
        Kinematics {
            x_wr: Iso3::identity(),
            x_wb: Vec::with_capacity(n),
            s: Vec::with_capacity(n),
            v: Vec::with_capacity(n),
            s_dot: Vec::with_capacity(n),
            a: Vec::with_capacity(n),
        }
    }

    /// The forward pass at (q, q̇, q̈) in place (q̈ = `None`: zero, so `a` is the bias J̇q̇
    /// part); allocation-free once the pass has held as many bodies (the control loop's).
    pub fn update(
        &mut self,
        model: &Model,
        x_wr: &Iso3,
        q: &[f64],
        qd: &[f64],
        qdd: Option<&[f64]>,
    ) {
        self.x_wr = *x_wr;
        body_poses_into(model, x_wr, q, &mut self.x_wb);
        let (x_wb, s, v, a) = (&self.x_wb, &mut self.s, &mut self.v, &mut self.a);
        s.clear();
        s.extend((0..model.ndof()).map(|i| subspace(model, i, &x_wb[i])));
        v.clear();
        a.clear();
        self.s_dot.clear();
        for (i, j) in model.joints.iter().enumerate() {
            let (vp, ap) = j
                .parent
                .map_or((Vec6::zeros(), Vec6::zeros()), |p| (v[p], a[p]));
            let vi = vp + s[i] * qd[i];
            let qdd_i = qdd.map_or(0.0, |qdd| qdd[i]);
            // Ṡ_i = v_i × S_i in world Plücker coordinates.
            let s_dot = motion_cross_times(&vi, &s[i]);
            let ai = ap + s[i] * qdd_i + s_dot * qd[i];
            v.push(vi);
            a.push(ai);
            self.s_dot.push(s_dot);
        }
    }

    /// Positions only (velocities and accelerations zero).
    pub fn at_rest(model: &Model, x_wr: &Iso3, q: &[f64]) -> Self {
        let z = vec![0.0; model.ndof()];
        Self::new(model, x_wr, q, &z, &z)
    }

    /// World pose of a body (`None`: the root).
    pub fn body_pose(&self, body: Option<usize>) -> Iso3 {
        body.map_or(self.x_wr, |b| self.x_wb[b])
    }

    /// World pose of frame `frame` of the model.
    pub fn frame_pose(&self, model: &Model, frame: usize) -> Iso3 {
        let f = &model.frames[frame];
        self.body_pose(f.body) * f.x_bf
    }

    /// Geometric Jacobian (6 × n, `[linear; angular]`, world) of the point `p_w` (world) that
    /// moves with `body`.
    pub fn point_jacobian(&self, model: &Model, body: Option<usize>, p_w: &Vec3) -> DMatrix<f64> {
        let mut jac = DMatrix::zeros(6, model.ndof());
        self.point_jacobian_into(model, body, p_w, &mut jac);
        jac
    }

    /// [`Kinematics::point_jacobian`] into `jac` (6 × n).
    pub fn point_jacobian_into(
        &self,
        model: &Model,
        body: Option<usize>,
        p_w: &Vec3,
        jac: &mut DMatrix<f64>,
    ) {
        jac.as_mut_slice().fill(0.0); // the slice: nalgebra's `fill` steps a strided iterator
        let Some(b) = body else { return };
        for i in 0..model.ndof() {
            if !model.supports(i, b) {
                continue;
            }
            let (w, v_o) = (top(&self.s[i]), bottom(&self.s[i]));
            // Velocity of the point from the Plücker column: v_p = v_O + ω × p.
            let v_p = v_o + w.cross(p_w);
            jac.fixed_view_mut::<3, 1>(0, i).copy_from(&v_p);
            jac.fixed_view_mut::<3, 1>(3, i).copy_from(&w);
        }
    }

    /// Twist `[v_p; ω]` of the point `p_w` moving with `body`.
    pub fn point_twist(&self, body: Option<usize>, p_w: &Vec3) -> Vec6 {
        let Some(b) = body else { return Vec6::zeros() };
        let (w, v_o) = (top(&self.v[b]), bottom(&self.v[b]));
        stack(&(v_o + w.cross(p_w)), &w)
    }

    /// Classical acceleration `[a_p; ω̇]` of the point `p_w` moving with `body`.
    /// Built with q̈ = 0 it is the bias term J̇q̇.
    pub fn point_acceleration(&self, body: Option<usize>, p_w: &Vec3) -> Vec6 {
        let Some(b) = body else { return Vec6::zeros() };
        let (w, v_o) = (top(&self.v[b]), bottom(&self.v[b]));
        let (wd, a_o) = (top(&self.a[b]), bottom(&self.a[b]));
        let v_p = v_o + w.cross(p_w);
        // a_p = a'_O + ω̇ × p + ω × v_p (spatial → classical acceleration).
        stack(&(a_o + wd.cross(p_w) + w.cross(&v_p)), &wd)
    }
}

/// Pose, twist, Jacobian and J̇q̇ of a frame fixed on a body at offset `x_bf`: the operational
/// space of a robot (its grasp frame, or the human grasp frame Σ_h through its own chain).
#[derive(Clone, Debug)]
pub struct FrameState {
    /// World pose of the frame.
    pub pose: Iso3,
    /// `[v; ω]` of the frame origin, world [m/s; rad/s].
    pub twist: Vec6,
    /// 6 × n geometric Jacobian, world, `[linear; angular]`.
    pub jacobian: DMatrix<f64>,
    /// J̇ q̇, world [m/s²; rad/s²].
    pub jdot_qd: Vec6,
}

impl FrameState {
    /// A frame state with room for an n-DOF Jacobian (fill it with [`FrameState::update`]).
    pub fn empty(n: usize) -> Self {
        FrameState {
            pose: Iso3::identity(),
            twist: Vec6::zeros(),
            jacobian: DMatrix::zeros(6, n),
            jdot_qd: Vec6::zeros(),
        }
    }

    /// The frame at `x_bf` on `body` from a pass at (q, q̇, q̈ = 0), in place.
    pub fn update(&mut self, model: &Model, k: &Kinematics, body: Option<usize>, x_bf: &Iso3) {
        self.pose = k.body_pose(body) * x_bf;
        let p = self.pose.translation.vector;
        self.twist = k.point_twist(body, &p);
        k.point_jacobian_into(model, body, &p, &mut self.jacobian);
        self.jdot_qd = k.point_acceleration(body, &p);
    }
}

/// Evaluates [`FrameState`] for a frame at `x_bf` on `body`.
pub fn frame_state(
    model: &Model,
    x_wr: &Iso3,
    q: &[f64],
    qd: &[f64],
    body: Option<usize>,
    x_bf: &Iso3,
) -> FrameState {
    let mut k = Kinematics::empty(model.ndof());
    k.update(model, x_wr, q, qd, None);
    let mut frame = FrameState::empty(model.ndof());
    frame.update(model, &k, body, x_bf);
    frame
}
