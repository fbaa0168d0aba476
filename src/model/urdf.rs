//! URDF → [`Model`] with urdf-rs: fixed joints merged, inertias combined by the parallel-axis
//! theorem, link names kept as frames. Tags urdf-rs does not model (`<transmission>`,
//! `<gazebo>`, a vendor's own) are ignored.
//!
//! What the loader repairs or simplifies it says in [`Loaded::notes`] (docs/robots.md):
//! - a gripper's joints (every joint with a `<mimic>` and the joint it mimics) and the joints
//!   named in [`LoadOptions::locked_joints`] are locked: merged as fixed joints at their lock
//!   position (0 clamped into the limits; a mimic at `multiplier·q + offset` of its master's);
//! - a link with zero mass is a frame: its `<inertia>` is not used;
//! - with [`InertiaPolicy::Balance`], principal moments that break the triangle inequality are
//!   raised until it holds.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use super::{Body, Frame, Joint, JointKind, Model, Shape, Visual};
use crate::math::{Iso3, Mat3, Vec3, pose_xyz_rpy};

#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("{path}: cannot read the URDF: {source}")]
    Read {
        path: PathBuf,
        source: urdf_rs::UrdfError,
    },
    #[error("{path}: {what}")]
    Invalid { path: PathBuf, what: String },
    /// A joint to lock that the URDF does not have.
    #[error("{path}: {what}")]
    Lock { path: PathBuf, what: String },
}

/// Why [`from_robot`] refused: the URDF itself, or the joints it was asked to lock.
enum Refused {
    Urdf(String),
    Lock(String),
}

impl From<String> for Refused {
    fn from(what: String) -> Self {
        Refused::Urdf(what)
    }
}

crate::choice! {
    /// What the loader does with a link whose inertia no rigid body has (scene key
    /// `team.inertia`).
    #[derive(Default)]
    pub enum InertiaPolicy {
        /// Refuse the URDF, naming the link and its principal moments.
        #[default]
        Refuse = "refuse",
        /// Raise the two smaller principal moments, equally, until the largest is their sum
        /// (MuJoCo's `balanceinertia` repairs the same defect), and note every change.
        Balance = "balance",
    }
}

/// How a URDF is read.
#[derive(Clone, Debug, Default)]
pub struct LoadOptions {
    pub inertia: InertiaPolicy,
    /// Joints to lock (merge as fixed at their lock position), by name, besides a gripper's
    /// mimic joints, which are always locked.
    pub locked_joints: Vec<String>,
    /// Folders searched for `package://NAME/…` meshes before the URDF's own folder tree (the
    /// entries of `ROS_PACKAGE_PATH`).
    pub package_path: Vec<PathBuf>,
}

/// A model and what the loader changed or could not use, one sentence each (the CLI prints
/// them as warnings).
#[derive(Clone, Debug)]
pub struct Loaded {
    pub model: Model,
    pub notes: Vec<String>,
}

impl Model {
    /// Loads a model from a URDF file with the default options, dropping the notes.
    pub fn from_urdf_file(path: &Path) -> Result<Model, ModelError> {
        Self::load_urdf_file(path, &LoadOptions::default()).map(|l| l.model)
    }

    /// Loads a model from URDF text (`origin` names it in errors) with the default options.
    pub fn from_urdf_str(text: &str, origin: &str) -> Result<Model, ModelError> {
        Self::load_urdf_str(text, origin, None, &LoadOptions::default()).map(|l| l.model)
    }

    /// Loads a model from a URDF file; its meshes resolve against its folder.
    pub fn load_urdf_file(path: &Path, options: &LoadOptions) -> Result<Loaded, ModelError> {
        let text = std::fs::read_to_string(path).map_err(|e| ModelError::Invalid {
            path: path.to_owned(),
            what: format!("cannot read the file: {e}"),
        })?;
        Self::load_urdf_str(&text, &path.to_string_lossy(), path.parent(), options)
    }

    /// Loads a model from URDF text; `folder` (the URDF's own, if it has one) anchors its
    /// relative and `package://` meshes.
    pub fn load_urdf_str(
        text: &str,
        origin: &str,
        folder: Option<&Path>,
        options: &LoadOptions,
    ) -> Result<Loaded, ModelError> {
        let robot = urdf_rs::read_from_string(text).map_err(|source| ModelError::Read {
            path: origin.into(),
            source,
        })?;
        let meshes = MeshResolver {
            folder: folder.map(Path::to_owned),
            package_path: options.package_path.clone(),
        };
        from_robot(&robot, options, &meshes).map_err(|r| match r {
            Refused::Urdf(what) => ModelError::Invalid {
                path: origin.into(),
                what,
            },
            Refused::Lock(what) => ModelError::Lock {
                path: origin.into(),
                what,
            },
        })
    }
}

fn iso(p: &urdf_rs::Pose) -> Iso3 {
    pose_xyz_rpy(p.xyz.0, p.rpy.0)
}

/// Inertial contribution of one URDF link expressed in its body frame.
struct Mass {
    m: f64,
    com: Vec3,
    /// about `com`, body axes
    inertia: Mat3,
}

/// One link's `<inertial>` in its own frame, as the loader uses it: checked, and with
/// [`InertiaPolicy::Balance`] repaired (`notes` says so). A massless link is a frame: `None`.
struct LinkInertial {
    m: f64,
    /// The `<inertial>` origin in the link frame.
    x_li: Iso3,
    /// About the COM, `<inertial>` axes [kg·m²].
    inertia: Mat3,
}

fn link_mass(inertial: &LinkInertial, x_bl: &Iso3) -> Mass {
    let x_bi = x_bl * inertial.x_li;
    let r = x_bi.rotation.to_rotation_matrix().into_inner();
    Mass {
        m: inertial.m,
        com: x_bi.translation.vector,
        inertia: r * inertial.inertia * r.transpose(),
    }
}

/// Combines point masses with inertias by the parallel-axis theorem.
fn combine(parts: &[Mass]) -> Mass {
    let m: f64 = parts.iter().map(|p| p.m).sum();
    if m <= 0.0 {
        return Mass {
            m: 0.0,
            com: Vec3::zeros(),
            inertia: Mat3::zeros(),
        };
    }
    let com = parts.iter().map(|p| p.m * p.com).sum::<Vec3>() / m;
    let inertia = parts
        .iter()
        .map(|p| {
            let d = p.com - com;
            p.inertia + p.m * (d.norm_squared() * Mat3::identity() - d * d.transpose())
        })
        .sum();
    Mass { m, com, inertia }
}

/// Principal moments of a symmetric inertia, ascending, and its principal axes (columns).
fn principal(i: &Mat3) -> ([f64; 3], Mat3) {
    let e = i.symmetric_eigen();
    let mut order = [0, 1, 2];
    order.sort_by(|&a, &b| e.eigenvalues[a].total_cmp(&e.eigenvalues[b]));
    let p = order.map(|k| e.eigenvalues[k]);
    let axes = Mat3::from_columns(&order.map(|k| e.eigenvectors.column(k).into_owned()));
    (p, axes)
}

/// The moments raised as [`InertiaPolicy::Balance`] does: the two smaller each by half the
/// excess of the largest over their sum, so that the largest equals their sum.
pub fn balanced_moments(p: [f64; 3]) -> [f64; 3] {
    let excess = p[2] - p[0] - p[1];
    if excess <= 0.0 {
        return p;
    }
    [p[0] + 0.5 * excess, p[1] + 0.5 * excess, p[2]]
}

/// The physical checks on one link's `<inertial>`: a finite mass ≥ 0, a finite origin, and an
/// inertia (when the mass is > 0) that is symmetric positive definite with principal moments
/// satisfying the triangle inequality (each at most the sum of the other two), as every rigid
/// body's does. A triangle-inequality defect is repaired under [`InertiaPolicy::Balance`].
fn link_inertial(
    link: &urdf_rs::Link,
    policy: InertiaPolicy,
    notes: &mut Vec<String>,
) -> Result<Option<LinkInertial>, String> {
    let name = &link.name;
    let inertial = &link.inertial;
    let m = inertial.mass.value;
    if !m.is_finite() || m < 0.0 {
        return Err(format!(
            "link `{name}`: mass {m} (expected a finite number ≥ 0)"
        ));
    }
    let o = &inertial.origin;
    if o.xyz.0.iter().chain(&o.rpy.0).any(|v| !v.is_finite()) {
        return Err(format!(
            "link `{name}`: the <inertial> origin {:?} {:?} is not finite",
            o.xyz.0, o.rpy.0
        ));
    }
    let i = &inertial.inertia;
    let entries = [i.ixx, i.ixy, i.ixz, i.iyy, i.iyz, i.izz];
    if entries.iter().any(|v| !v.is_finite()) {
        return Err(format!("link `{name}`: inertia {entries:?} is not finite"));
    }
    if m == 0.0 {
        if entries.iter().any(|&v| v != 0.0) {
            notes.push(format!(
                "link `{name}`: mass 0 with a non-zero inertia {entries:?}; a massless link is \
                 a frame, so its inertia is not used"
            ));
        }
        return Ok(None);
    }
    let i_l = Mat3::new(
        i.ixx, i.ixy, i.ixz, i.ixy, i.iyy, i.iyz, i.ixz, i.iyz, i.izz,
    );
    let (p, axes) = principal(&i_l);
    let scale = p[2].abs().max(1e-12);
    if p[0] <= 0.0 {
        return Err(format!(
            "link `{name}`: inertia is not positive definite (principal moments {p:?})"
        ));
    }
    let mut inertia = i_l;
    if p[2] > p[0] + p[1] + 1e-9 * scale {
        match policy {
            InertiaPolicy::Refuse => {
                return Err(format!(
                    "link `{name}`: principal moments {p:?} break the triangle inequality \
                     (the largest exceeds the sum of the others: no rigid body has them); \
                     team.inertia = \"balance\" raises the two smaller until it holds"
                ));
            }
            InertiaPolicy::Balance => {
                let b = balanced_moments(p);
                inertia = axes * Mat3::from_diagonal(&Vec3::from(b)) * axes.transpose();
                notes.push(format!(
                    "link `{name}`: principal moments {p:.6?} break the triangle inequality; \
                     balanced to {b:.6?} kg·m² (team.inertia = \"balance\")"
                ));
            }
        }
    }
    Ok(Some(LinkInertial {
        m,
        x_li: iso(&inertial.origin),
        inertia,
    }))
}

/// The checks on one joint's numbers: a finite origin and axis, limits that are numbers.
fn check_joint(j: &urdf_rs::Joint) -> Result<(), String> {
    let o = &j.origin;
    if o.xyz.0.iter().chain(&o.rpy.0).any(|v| !v.is_finite()) {
        return Err(format!(
            "joint `{}`: origin {:?} {:?} is not finite",
            j.name, o.xyz.0, o.rpy.0
        ));
    }
    if j.axis.xyz.0.iter().any(|v| !v.is_finite()) {
        return Err(format!(
            "joint `{}`: axis {:?} is not finite",
            j.name, j.axis.xyz.0
        ));
    }
    let l = &j.limit;
    if [l.lower, l.upper, l.effort, l.velocity]
        .iter()
        .any(|v| v.is_nan())
    {
        return Err(format!(
            "joint `{}`: a limit is NaN (lower {}, upper {}, effort {}, velocity {})",
            j.name, l.lower, l.upper, l.effort, l.velocity
        ));
    }
    if l.effort < 0.0 || l.velocity < 0.0 {
        return Err(format!(
            "joint `{}`: effort {} and velocity {} must be ≥ 0 (0: unlimited)",
            j.name, l.effort, l.velocity
        ));
    }
    Ok(())
}

/// The joints by their parent link, and the one root link: the URDF must be a tree.
#[allow(clippy::type_complexity)]
fn tree<'a>(
    robot: &'a urdf_rs::Robot,
    links: &HashMap<&'a str, &'a urdf_rs::Link>,
) -> Result<(HashMap<&'a str, Vec<&'a urdf_rs::Joint>>, &'a str), String> {
    let mut children: HashMap<&str, Vec<&urdf_rs::Joint>> = HashMap::new();
    let mut has_parent: HashMap<&str, &str> = HashMap::new();
    for j in &robot.joints {
        for l in [&j.parent.link, &j.child.link] {
            if !links.contains_key(l.as_str()) {
                return Err(format!("joint `{}` names an unknown link `{l}`", j.name));
            }
        }
        if let Some(prev) = has_parent.insert(&j.child.link, &j.name) {
            return Err(format!(
                "link `{}` is the child of two joints (`{prev}`, `{}`): URDF must be a tree",
                j.child.link, j.name
            ));
        }
        children.entry(&j.parent.link).or_default().push(j);
    }
    let roots: Vec<&str> = robot
        .links
        .iter()
        .map(|l| l.name.as_str())
        .filter(|l| !has_parent.contains_key(l))
        .collect();
    let [root] = roots[..] else {
        return Err(format!("expected exactly one root link, found {roots:?}"));
    };
    Ok((children, root))
}

/// The lock position of every locked joint by name: the joints [`LoadOptions::locked_joints`]
/// names, every joint with a `<mimic>` and every joint one mimics. A locked joint sits at 0
/// clamped into its limits; a mimic at `multiplier·q_master + offset`.
fn lock_positions<'a>(
    robot: &'a urdf_rs::Robot,
    options: &LoadOptions,
    notes: &mut Vec<String>,
) -> Result<HashMap<&'a str, f64>, String> {
    let by_name: HashMap<&str, &urdf_rs::Joint> =
        robot.joints.iter().map(|j| (j.name.as_str(), j)).collect();
    for name in &options.locked_joints {
        if !by_name.contains_key(name.as_str()) {
            return Err(format!(
                "there is no joint `{name}` to lock; joints: {:?}",
                robot.joints.iter().map(|j| &j.name).collect::<Vec<_>>()
            ));
        }
    }
    let home = |j: &urdf_rs::Joint| match j.joint_type {
        urdf_rs::JointType::Continuous => 0.0,
        _ => 0.0f64.clamp(j.limit.lower.min(j.limit.upper), j.limit.upper),
    };
    let mut positions = HashMap::new();
    for j in &robot.joints {
        let value = match &j.mimic {
            None if options.locked_joints.contains(&j.name) => home(j),
            None if robot
                .joints
                .iter()
                .any(|o| o.mimic.as_ref().is_some_and(|m| m.joint == j.name)) =>
            {
                home(j)
            }
            None => continue,
            Some(m) => {
                // Follow the chain of mimics to a joint that mimics none.
                let (mut factor, mut shift, mut master) = (1.0, 0.0, m);
                let mut seen = 0;
                let root = loop {
                    factor *= master.multiplier.unwrap_or(1.0);
                    shift = shift * master.multiplier.unwrap_or(1.0) + master.offset.unwrap_or(0.0);
                    let Some(&next) = by_name.get(master.joint.as_str()) else {
                        return Err(format!(
                            "joint `{}` mimics `{}`, which is not a joint of the URDF",
                            j.name, master.joint
                        ));
                    };
                    match &next.mimic {
                        Some(n) if seen < robot.joints.len() => {
                            master = n;
                            seen += 1;
                        }
                        Some(_) => {
                            return Err(format!("joint `{}`: its mimics form a cycle", j.name));
                        }
                        None => break next,
                    }
                };
                factor * home(root) + shift
            }
        };
        if !matches!(j.joint_type, urdf_rs::JointType::Fixed) {
            let why = match &j.mimic {
                _ if options.locked_joints.contains(&j.name) => "team.locked_joints".to_owned(),
                Some(m) => format!("it mimics `{}`", m.joint),
                None => "a mimic joint follows it".to_owned(),
            };
            notes.push(format!("joint `{}` is locked at {value} ({why})", j.name));
        }
        positions.insert(j.name.as_str(), value);
    }
    Ok(positions)
}

/// What a URDF joint is in the model: a movable joint, or (fixed, or locked) a weld whose
/// child frame sits at the given pose in the parent body.
enum JointRole {
    Moves(Joint),
    Welded(Iso3),
}

/// A URDF joint in the model (`x_pj`: its frame in its parent body; `lock`: its lock
/// position, if it is locked).
fn joint_role(
    j: &urdf_rs::Joint,
    parent: Option<usize>,
    x_pj: Iso3,
    lock: Option<f64>,
) -> Result<JointRole, String> {
    let kind = match j.joint_type {
        urdf_rs::JointType::Fixed => return Ok(JointRole::Welded(x_pj)),
        urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => JointKind::Revolute,
        urdf_rs::JointType::Prismatic => JointKind::Prismatic,
        ref other => {
            return Err(format!(
                "joint `{}` has type {other:?}; only revolute, continuous, prismatic and fixed are supported",
                j.name
            ));
        }
    };
    let axis = Vec3::from(j.axis.xyz.0);
    if axis.norm() < 1e-9 {
        return Err(format!("joint `{}` has a zero axis", j.name));
    }
    let axis = axis.normalize();
    if let Some(q) = lock {
        let motion = match kind {
            JointKind::Revolute => Iso3::from_parts(
                Default::default(),
                crate::math::Quat::from_axis_angle(&nalgebra::Unit::new_unchecked(axis), q),
            ),
            JointKind::Prismatic => Iso3::translation(axis.x * q, axis.y * q, axis.z * q),
        };
        return Ok(JointRole::Welded(x_pj * motion));
    }
    let (lower, upper) = if matches!(j.joint_type, urdf_rs::JointType::Continuous) {
        (f64::NEG_INFINITY, f64::INFINITY)
    } else {
        (j.limit.lower, j.limit.upper)
    };
    if lower > upper {
        return Err(format!(
            "joint `{}`: lower limit {lower} > upper {upper}",
            j.name
        ));
    }
    // A limit of 0 in the URDF means "not given".
    let given = |v: f64| if v > 0.0 { v } else { f64::INFINITY };
    Ok(JointRole::Moves(Joint {
        name: j.name.clone(),
        kind,
        parent,
        x_pj,
        axis,
        lower,
        upper,
        effort: given(j.limit.effort),
        velocity: given(j.limit.velocity),
    }))
}

/// Where a URDF's meshes are: its own folder (relative paths, and `package://` by walking up
/// its folder tree) and `ROS_PACKAGE_PATH`'s folders.
struct MeshResolver {
    folder: Option<PathBuf>,
    package_path: Vec<PathBuf>,
}

impl MeshResolver {
    /// The candidate files for a mesh's `filename`, in the order they are tried.
    fn candidates(&self, filename: &str) -> Vec<PathBuf> {
        if let Some(rest) = filename.strip_prefix("package://") {
            let (package, inner) = rest.split_once('/').unwrap_or((rest, ""));
            let mut out: Vec<PathBuf> = self
                .package_path
                .iter()
                .map(|d| d.join(package).join(inner))
                .collect();
            let mut dir = self.folder.as_deref();
            while let Some(d) = dir {
                if d.file_name().is_some_and(|n| n == package) {
                    out.push(d.join(inner));
                }
                out.push(d.join(package).join(inner));
                dir = d.parent();
            }
            out
        } else if let Some(abs) = filename.strip_prefix("file://") {
            vec![PathBuf::from(abs)]
        } else {
            let p = Path::new(filename);
            match &self.folder {
                Some(d) if p.is_relative() => vec![d.join(p)],
                _ => vec![p.to_owned()],
            }
        }
    }

    /// The mesh file, if one of the candidates exists.
    fn resolve(&self, filename: &str) -> Option<PathBuf> {
        self.candidates(filename).into_iter().find(|p| p.is_file())
    }
}

/// A URDF primitive as a model shape (meshes and capsules are not primitives).
fn primitive(g: &urdf_rs::Geometry) -> Option<Shape> {
    Some(match g {
        urdf_rs::Geometry::Box { size } => Shape::Box { size: size.0 },
        urdf_rs::Geometry::Cylinder { radius, length } => Shape::Cylinder {
            radius: *radius,
            length: *length,
        },
        urdf_rs::Geometry::Sphere { radius } => Shape::Sphere { radius: *radius },
        _ => return None,
    })
}

/// The box with a link's mass and inertia, at its inertial frame: a stand-in for a visual
/// that cannot be drawn (for a box, I_x = m (b² + c²)/12, so b² = 6 (I_y + I_z − I_x)/m).
fn inertia_box(inertial: &LinkInertial) -> Option<(Iso3, Shape)> {
    let (p, axes) = principal(&inertial.inertia);
    let sum = p[0] + p[1] + p[2];
    let side = |k: usize| (6.0 * (sum - 2.0 * p[k]) / inertial.m).max(0.0).sqrt();
    let rotation = nalgebra::Rotation3::from_matrix_unchecked(axes);
    let rotation = if axes.determinant() < 0.0 {
        nalgebra::Rotation3::from_matrix_unchecked(-axes)
    } else {
        rotation
    };
    let size = [side(0), side(1), side(2)];
    (size.iter().all(|s| s.is_finite()) && size.iter().any(|&s| s > 0.0)).then(|| {
        (
            inertial.x_li * Iso3::from_parts(Default::default(), rotation.into()),
            Shape::Box { size },
        )
    })
}

/// A link's visuals, posed in the body the link is welded to: primitives as they are, meshes
/// by their resolved file. A mesh that cannot be found or drawn is replaced by the link's
/// first primitive collision shape, or else its inertia box, and `notes` says so.
fn link_visuals(
    link: &urdf_rs::Link,
    inertial: Option<&LinkInertial>,
    body: Option<usize>,
    x_bl: &Iso3,
    meshes: &MeshResolver,
    notes: &mut Vec<String>,
) -> Vec<Visual> {
    let mut out = vec![];
    for v in &link.visual {
        let x_lv = iso(&v.origin);
        let shape = match &v.geometry {
            urdf_rs::Geometry::Mesh { filename, scale } => {
                let scale = scale.map_or([1.0; 3], |s| s.0);
                let drawable = |p: &Path| {
                    p.extension()
                        .and_then(|e| e.to_str())
                        .is_some_and(|e| MESH_FORMATS.contains(&e.to_ascii_lowercase().as_str()))
                };
                match meshes.resolve(filename) {
                    Some(path) if drawable(&path) => Some((x_lv, Shape::Mesh { path, scale })),
                    found => {
                        let why = match found {
                            Some(p) => format!(
                                "{} is in a format the viewer does not read (it reads {})",
                                p.display(),
                                MESH_FORMATS.join(", ")
                            ),
                            None => format!("mesh {filename:?} is not found"),
                        };
                        let stand_in = link
                            .collision
                            .iter()
                            .find_map(|c| primitive(&c.geometry).map(|s| (iso(&c.origin), s)))
                            .map(|s| (s, "its collision primitive"))
                            .or_else(|| {
                                inertial
                                    .and_then(inertia_box)
                                    .map(|s| (s, "its inertia box"))
                            });
                        notes.push(format!(
                            "link `{}`: {why}; drawn as {}",
                            link.name,
                            stand_in.as_ref().map_or("nothing", |(_, w)| w)
                        ));
                        stand_in.map(|(s, _)| s)
                    }
                }
            }
            g => primitive(g).map(|s| (x_lv, s)),
        };
        if let Some((x_lv, shape)) = shape {
            out.push(Visual {
                body,
                x_bv: x_bl * x_lv,
                shape,
            });
        }
    }
    out
}

/// Mesh formats the viewer draws (Rerun's Asset3D): by file extension, lower case.
pub const MESH_FORMATS: [&str; 4] = ["stl", "obj", "glb", "gltf"];

fn from_robot(
    robot: &urdf_rs::Robot,
    options: &LoadOptions,
    meshes: &MeshResolver,
) -> Result<Loaded, Refused> {
    let mut notes = vec![];
    let mut inertials: HashMap<&str, LinkInertial> = HashMap::new();
    for link in &robot.links {
        if let Some(i) = link_inertial(link, options.inertia, &mut notes)? {
            inertials.insert(&link.name, i);
        }
    }
    for j in &robot.joints {
        check_joint(j)?;
    }
    let locks = lock_positions(robot, options, &mut notes).map_err(Refused::Lock)?;
    let links: HashMap<&str, &urdf_rs::Link> =
        robot.links.iter().map(|l| (l.name.as_str(), l)).collect();
    let (children, root) = tree(robot, &links)?;
    let mut model = Model {
        name: robot.name.clone(),
        joints: vec![],
        bodies: vec![],
        frames: vec![],
        visuals: vec![],
        gravity: Vec3::new(0.0, 0.0, -9.81),
    };
    let mut masses: Vec<Vec<Mass>> = vec![];
    // Depth-first walk: (link, body it is welded to, pose of the link in that body's frame).
    let mut stack: Vec<(&str, Option<usize>, Iso3)> = vec![(root, None, Iso3::identity())];
    while let Some((name, body, x_bl)) = stack.pop() {
        let link = links[name];
        model.frames.push(Frame {
            name: name.to_owned(),
            body,
            x_bf: x_bl,
        });
        let inertial = inertials.get(name);
        if let (Some(b), Some(i)) = (body, inertial) {
            masses[b].push(link_mass(i, &x_bl));
        }
        model.visuals.extend(link_visuals(
            link, inertial, body, &x_bl, meshes, &mut notes,
        ));
        // Reverse so that the first child in the file is visited first.
        for j in children.get(name).into_iter().flatten().rev() {
            let x_pj = x_bl * iso(&j.origin);
            let lock = locks.get(j.name.as_str()).copied();
            let joint = match joint_role(j, body, x_pj, lock)? {
                JointRole::Welded(x_bc) => {
                    stack.push((&j.child.link, body, x_bc));
                    continue;
                }
                JointRole::Moves(joint) => joint,
            };
            model.joints.push(joint);
            model.bodies.push(Body {
                name: j.child.link.clone(),
                mass: 0.0,
                com: Vec3::zeros(),
                inertia: Mat3::zeros(),
            });
            masses.push(vec![]);
            stack.push((
                &j.child.link,
                Some(model.joints.len() - 1),
                Iso3::identity(),
            ));
        }
    }
    for (body, parts) in model.bodies.iter_mut().zip(&masses) {
        let m = combine(parts);
        if m.m <= 0.0 {
            return Err(Refused::Urdf(format!(
                "moving body `{}` has no mass: every link moved by a joint needs an <inertial>",
                body.name
            )));
        }
        body.mass = m.m;
        body.com = m.com;
        body.inertia = m.inertia;
    }
    if model.joints.is_empty() {
        return Err(Refused::Urdf("the URDF has no movable joint".into()));
    }
    Ok(Loaded { model, notes })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parallel_axis_combination_matches_closed_form() {
        // Two 1 kg point masses at x = ±0.5: I_yy = I_zz = 2 · 1 · 0.25 = 0.5, I_xx = 0.
        let p = |x: f64| Mass {
            m: 1.0,
            com: Vec3::new(x, 0.0, 0.0),
            inertia: Mat3::zeros(),
        };
        let c = combine(&[p(0.5), p(-0.5)]);
        println!("combined inertia diag = {:?}", c.inertia.diagonal());
        assert!((c.inertia[(1, 1)] - 0.5).abs() < 1e-15);
        assert!((c.inertia[(2, 2)] - 0.5).abs() < 1e-15);
        assert!(c.inertia[(0, 0)].abs() < 1e-15 && c.com.norm() < 1e-15);
    }
}
