//! URDF → [`Model`] with urdf-rs: fixed joints merged, inertias combined by the parallel-axis
//! theorem, link names kept as frames.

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
}

impl Model {
    /// Loads a model from a URDF file.
    pub fn from_urdf_file(path: &Path) -> Result<Model, ModelError> {
        let robot = urdf_rs::read_file(path).map_err(|source| ModelError::Read {
            path: path.to_owned(),
            source,
        })?;
        from_robot(&robot).map_err(|what| ModelError::Invalid {
            path: path.to_owned(),
            what,
        })
    }

    /// Loads a model from URDF text (`origin` names it in errors).
    pub fn from_urdf_str(text: &str, origin: &str) -> Result<Model, ModelError> {
        let robot = urdf_rs::read_from_string(text).map_err(|source| ModelError::Read {
            path: origin.into(),
            source,
        })?;
        from_robot(&robot).map_err(|what| ModelError::Invalid {
            path: origin.into(),
            what,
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

fn link_mass(link: &urdf_rs::Link, x_bl: &Iso3) -> Mass {
    let i = &link.inertial.inertia;
    let i_l = Mat3::new(
        i.ixx, i.ixy, i.ixz, i.ixy, i.iyy, i.iyz, i.ixz, i.iyz, i.izz,
    );
    let x_bi = x_bl * iso(&link.inertial.origin);
    let r = x_bi.rotation.to_rotation_matrix().into_inner();
    Mass {
        m: link.inertial.mass.value,
        com: x_bi.translation.vector,
        inertia: r * i_l * r.transpose(),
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

/// The physical checks on one link's `<inertial>`: a finite mass ≥ 0, a finite origin, and an
/// inertia (when the mass is > 0) that is symmetric positive definite with principal moments
/// satisfying the triangle inequality (each at most the sum of the other two), as every rigid
/// body's does.
fn check_inertial(link: &urdf_rs::Link) -> Result<(), String> {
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
    if m > 0.0 {
        let i_l = Mat3::new(
            i.ixx, i.ixy, i.ixz, i.ixy, i.iyy, i.iyz, i.ixz, i.iyz, i.izz,
        );
        let mut p = i_l.symmetric_eigenvalues().as_slice().to_vec();
        p.sort_by(f64::total_cmp);
        let scale = p[2].abs().max(1e-12);
        if p[0] <= 0.0 {
            return Err(format!(
                "link `{name}`: inertia is not positive definite (principal moments {p:?})"
            ));
        }
        if p[2] > p[0] + p[1] + 1e-9 * scale {
            return Err(format!(
                "link `{name}`: principal moments {p:?} break the triangle inequality \
                 (the largest exceeds the sum of the others: no rigid body has them)"
            ));
        }
    }
    Ok(())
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

/// A movable joint of the URDF (`x_pj`: its frame in its parent body); `None` for a fixed
/// one.
fn movable_joint(
    j: &urdf_rs::Joint,
    parent: Option<usize>,
    x_pj: Iso3,
) -> Result<Option<Joint>, String> {
    let kind = match j.joint_type {
        urdf_rs::JointType::Fixed => return Ok(None),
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
    Ok(Some(Joint {
        name: j.name.clone(),
        kind,
        parent,
        x_pj,
        axis: axis.normalize(),
        lower,
        upper,
        effort: given(j.limit.effort),
        velocity: given(j.limit.velocity),
    }))
}

/// A link's visuals (boxes, cylinders, spheres; meshes and capsules are not drawn), posed in
/// the body the link is welded to.
fn link_visuals(link: &urdf_rs::Link, body: Option<usize>, x_bl: &Iso3) -> Vec<Visual> {
    link.visual
        .iter()
        .filter_map(|v| {
            let shape = match &v.geometry {
                urdf_rs::Geometry::Box { size } => Shape::Box { size: size.0 },
                urdf_rs::Geometry::Cylinder { radius, length } => Shape::Cylinder {
                    radius: *radius,
                    length: *length,
                },
                urdf_rs::Geometry::Sphere { radius } => Shape::Sphere { radius: *radius },
                _ => return None,
            };
            Some(Visual {
                body,
                x_bv: x_bl * iso(&v.origin),
                shape,
            })
        })
        .collect()
}

fn from_robot(robot: &urdf_rs::Robot) -> Result<Model, String> {
    for link in &robot.links {
        check_inertial(link)?;
    }
    for j in &robot.joints {
        check_joint(j)?;
    }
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
        if let Some(b) = body {
            masses[b].push(link_mass(link, &x_bl));
        }
        model.visuals.extend(link_visuals(link, body, &x_bl));
        // Reverse so that the first child in the file is visited first.
        for j in children.get(name).into_iter().flatten().rev() {
            let x_pj = x_bl * iso(&j.origin);
            let Some(joint) = movable_joint(j, body, x_pj)? else {
                stack.push((&j.child.link, body, x_pj));
                continue;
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
            return Err(format!(
                "moving body `{}` has no mass: every link moved by a joint needs an <inertial>",
                body.name
            ));
        }
        body.mass = m.m;
        body.com = m.com;
        body.inertia = m.inertia;
    }
    if model.joints.is_empty() {
        return Err("the URDF has no movable joint".into());
    }
    Ok(model)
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
