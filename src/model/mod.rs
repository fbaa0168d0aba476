//! The robot's own model, built from its URDF with urdf-rs (Pinocchio's `Model`): the moving
//! bodies, their joints and fixed frames. It never changes during a run; algorithms are free
//! functions in [`kinematics`], [`dynamics`] and [`ik`] that take it plus a state.
//!
//! Fixed URDF joints are merged: the inertia of a link welded to its parent is added to the
//! parent's moving body, and named links become [`Frame`]s (so `grasp` is a frame of the last
//! body). One body per movable joint, in depth-first order of the URDF tree, which for the mobile
//! Smart SiX is `base_x, base_y, j1 … j6` (docs/architecture.md, "Frames and conventions").

pub mod derive;
pub mod dynamics;
pub mod human;
pub mod ik;
pub mod kinematics;
pub mod regressor;
pub mod schedule;
mod urdf;

use crate::math::{Iso3, Mat3, Vec3};

pub use urdf::{InertiaPolicy, LoadOptions, Loaded, MESH_FORMATS, ModelError, balanced_moments};

/// Kind of a movable joint.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    Revolute,
    Prismatic,
}

/// A movable 1-DOF joint and the body it moves (index = body index = DOF index).
#[derive(Clone, Debug)]
pub struct Joint {
    pub name: String,
    pub kind: JointKind,
    /// Body this joint hangs from (`None`: the robot's root, fixed to the world).
    pub parent: Option<usize>,
    /// Joint frame in the parent body frame; at q = 0 the child body frame equals it.
    pub x_pj: Iso3,
    /// Unit joint axis in the child body frame.
    pub axis: Vec3,
    /// Position limits [rad or m].
    pub lower: f64,
    pub upper: f64,
    /// Effort limit [N·m or N] and speed limit [rad/s or m/s].
    pub effort: f64,
    pub velocity: f64,
}

/// Inertial data of a moving body (URDF links welded together).
#[derive(Clone, Debug)]
pub struct Body {
    /// Name of the URDF link that carries the joint.
    pub name: String,
    /// Mass [kg].
    pub mass: f64,
    /// Centre of mass in the body frame [m].
    pub com: Vec3,
    /// Inertia about the centre of mass, body axes [kg·m²].
    pub inertia: Mat3,
}

/// A named frame rigidly attached to a body (a URDF link merged away, e.g. `grasp`).
#[derive(Clone, Debug)]
pub struct Frame {
    pub name: String,
    /// Body the frame is attached to (`None`: the root).
    pub body: Option<usize>,
    /// Frame pose in the body frame.
    pub x_bf: Iso3,
}

/// A visual primitive, for the viewer.
#[derive(Clone, Debug)]
pub struct Visual {
    /// Body it moves with (`None`: the root).
    pub body: Option<usize>,
    /// Pose of the primitive in the body frame (cylinders along its z, as in URDF).
    pub x_bv: Iso3,
    pub shape: Shape,
}

#[derive(Clone, Debug)]
pub enum Shape {
    Box {
        size: [f64; 3],
    },
    Cylinder {
        radius: f64,
        length: f64,
    },
    Sphere {
        radius: f64,
    },
    /// A mesh file in one of [`MESH_FORMATS`], resolved; `scale` per axis of its own frame.
    Mesh {
        path: std::path::PathBuf,
        scale: [f64; 3],
    },
}

/// A robot model: a kinematic tree of 1-DOF joints.
#[derive(Clone, Debug)]
pub struct Model {
    pub name: String,
    pub joints: Vec<Joint>,
    pub bodies: Vec<Body>,
    pub frames: Vec<Frame>,
    pub visuals: Vec<Visual>,
    /// Gravity, world frame [m/s²].
    pub gravity: Vec3,
}

impl Model {
    /// Number of degrees of freedom (= joints = bodies).
    pub fn ndof(&self) -> usize {
        self.joints.len()
    }

    /// Index of the frame with this name.
    pub fn frame_id(&self, name: &str) -> Option<usize> {
        self.frames.iter().position(|f| f.name == name)
    }

    /// True when body `a` is `b` or one of its ancestors.
    pub fn supports(&self, a: usize, b: usize) -> bool {
        let mut k = Some(b);
        while let Some(i) = k {
            if i == a {
                return true;
            }
            k = self.joints[i].parent;
        }
        false
    }

    /// Total mass of the moving bodies [kg].
    pub fn total_mass(&self) -> f64 {
        self.bodies.iter().map(|b| b.mass).sum()
    }

    /// Joint position limits as (lower, upper) vectors.
    pub fn position_limits(&self) -> (Vec<f64>, Vec<f64>) {
        (
            self.joints.iter().map(|j| j.lower).collect(),
            self.joints.iter().map(|j| j.upper).collect(),
        )
    }
}
