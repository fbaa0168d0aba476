//! A robot as a rapier multibody built from its [`Model`]: a fixed root at its placement and one
//! link per model body, with the model's mass properties (docs/architecture.md, "The physics with
//! rapier").

use nalgebra::DVector;
use rapier3d_f64::prelude::*;

use crate::math::glam::{pose_from_na, pose_to_na, vec_from_na, vec_to_na};
use crate::math::{Iso3, Quat, Vec3};
use crate::model::{JointKind, Model};

/// Handles of one robot in the rapier world.
#[derive(Clone, Debug)]
pub struct RobotBodies {
    pub root: RigidBodyHandle,
    /// One rigid body per model body (model order).
    pub links: Vec<RigidBodyHandle>,
    pub multibody: MultibodyIndex,
    /// Multibody link id of each model body.
    pub link_ids: Vec<usize>,
    /// Rapier's DOF index (assembly id) of each model joint.
    pub dof: Vec<usize>,
    /// Joint axis of each model joint in its body frame.
    pub axes: Vec<Vec3>,
    pub kinds: Vec<JointKind>,
}

/// Rotation taking the x axis onto `axis` (rapier's 1-DOF joints move along/about local x).
fn x_to(axis: &Vec3) -> Quat {
    Quat::rotation_between(&Vec3::x(), axis)
        .unwrap_or_else(|| Quat::from_axis_angle(&Vec3::z_axis(), std::f64::consts::PI))
}

/// One link as a dynamic body at its pose, with the URDF's mass properties.
fn insert_link(
    body: &crate::model::Body,
    x_wb: &Iso3,
    bodies: &mut RigidBodySet,
    colliders: &ColliderSet,
) -> RigidBodyHandle {
    let i_b = &body.inertia;
    let inertia = rapier3d_f64::math::Matrix::from_cols_array(&[
        i_b[(0, 0)],
        i_b[(1, 0)],
        i_b[(2, 0)],
        i_b[(0, 1)],
        i_b[(1, 1)],
        i_b[(2, 1)],
        i_b[(0, 2)],
        i_b[(1, 2)],
        i_b[(2, 2)],
    ]);
    let mp = MassProperties::with_inertia_matrix(vec_from_na(&body.com), body.mass, inertia);
    let h = bodies.insert(
        RigidBodyBuilder::dynamic()
            .pose(pose_from_na(x_wb))
            .additional_mass_properties(mp)
            .can_sleep(false)
            .build(),
    );
    // NOTE: additional mass properties are folded in at the next step only; do it now so
    // the multibody's mass matrix and Jacobians are right at t = 0.
    bodies[h].recompute_mass_properties_from_colliders(colliders);
    h
}

/// A URDF joint as a rapier multibody joint: its axis along the joint frames' x.
fn joint_data(joint: &crate::model::Joint) -> GenericJoint {
    let align = x_to(&joint.axis);
    let frame1 = joint.x_pj * Iso3::from_parts(Default::default(), align);
    let frame2 = Iso3::from_parts(Default::default(), align);
    let locked = match joint.kind {
        JointKind::Revolute => JointAxesMask::LOCKED_REVOLUTE_AXES,
        JointKind::Prismatic => JointAxesMask::LOCKED_PRISMATIC_AXES,
    };
    GenericJointBuilder::new(locked)
        .local_frame1(pose_from_na(&frame1))
        .local_frame2(pose_from_na(&frame2))
        .build()
}

pub fn insert_robot(
    model: &Model,
    x_wr: &Iso3,
    q0: &[f64],
    joint_friction: f64,
    bodies: &mut RigidBodySet,
    colliders: &ColliderSet,
    multibody_joints: &mut MultibodyJointSet,
) -> RobotBodies {
    let root = bodies.insert(RigidBodyBuilder::fixed().pose(pose_from_na(x_wr)));
    let x0 = crate::model::kinematics::body_poses(model, x_wr, &vec![0.0; model.ndof()]);
    let mut links = Vec::with_capacity(model.ndof());
    for (i, (joint, body)) in model.joints.iter().zip(&model.bodies).enumerate() {
        let h = insert_link(body, &x0[i], bodies, colliders);
        let parent = joint.parent.map_or(root, |p| links[p]);
        multibody_joints
            .insert(parent, h, joint_data(joint), true)
            .expect("a chain of fresh bodies is always a valid multibody");
        links.push(h);
    }
    let multibody = multibody_joints
        .rigid_body_link(links[0])
        .expect("inserted above")
        .multibody;
    let link_ids: Vec<usize> = links
        .iter()
        .map(|&h| {
            multibody_joints
                .rigid_body_link(h)
                .expect("inserted above")
                .id
        })
        .collect();
    let mb = multibody_joints
        .get_multibody_mut(multibody)
        .expect("inserted above");
    // NOTE: the root starts as a free joint at the identity; this collapses it to a fixed
    // joint at the root body's pose (take_body_pose = true).
    mb.forward_kinematics(bodies, true);
    let dof: Vec<usize> = link_ids
        .iter()
        .map(|&id| mb.link(id).expect("link exists").assembly_id())
        .collect();
    let mut disp = vec![0.0; mb.ndofs()];
    for (i, &d) in dof.iter().enumerate() {
        disp[d] = q0[i];
    }
    mb.apply_displacements(&disp);
    // Rapier adds 0.1 of joint damping per DOF by default; the scene's viscous friction instead.
    mb.damping_mut().fill(joint_friction);
    mb.forward_kinematics(bodies, false);
    mb.update_rigid_bodies(bodies, true);
    RobotBodies {
        root,
        links,
        multibody,
        link_ids,
        dof,
        axes: model.joints.iter().map(|j| j.axis).collect(),
        kinds: model.joints.iter().map(|j| j.kind).collect(),
    }
}

impl RobotBodies {
    /// Joint positions and velocities in model order.
    pub fn joint_state(&self, mbs: &MultibodyJointSet) -> (DVector<f64>, DVector<f64>) {
        self.joint_state_of(mbs.get_multibody(self.multibody).expect("robot multibody"))
    }

    /// Same, from the multibody itself.
    pub fn joint_state_of(&self, mb: &Multibody) -> (DVector<f64>, DVector<f64>) {
        let n = self.links.len();
        let (mut q, mut qd) = (DVector::zeros(n), DVector::zeros(n));
        self.joint_state_into(mb, &mut q, &mut qd);
        (q, qd)
    }

    /// Same, into `q` and `qd` (n; no allocation).
    pub fn joint_state_into(&self, mb: &Multibody, q: &mut DVector<f64>, qd: &mut DVector<f64>) {
        let v = mb.generalized_velocity();
        for i in 0..self.links.len() {
            let c = mb.link(self.link_ids[i]).expect("link").joint.coords();
            q[i] = match self.kinds[i] {
                JointKind::Prismatic => c[0],
                JointKind::Revolute => c[3],
            };
            qd[i] = v[self.dof[i]];
        }
    }

    /// Applies joint torques/forces (model order) as equal and opposite link wrenches on child
    /// and parent; rapier maps them through the multibody Jacobian (Σ Jᵀ w = τ).
    /// Prismatic: the reaction on the parent acts at the child's COM so no spurious moment
    /// reaches the ancestors.
    pub fn apply_torques(
        &self,
        tau: &DVector<f64>,
        bodies: &mut RigidBodySet,
        joints: &[crate::model::Joint],
    ) {
        for i in 0..self.links.len() {
            let child = self.links[i];
            let parent = joints[i].parent.map_or(self.root, |p| self.links[p]);
            let axis_w = vec_to_na(bodies[child].rotation() * vec_from_na(&self.axes[i]));
            let w = vec_from_na(&(axis_w * tau[i]));
            match self.kinds[i] {
                JointKind::Revolute => {
                    bodies[child].add_torque(w, true);
                    bodies[parent].add_torque(-w, true);
                }
                JointKind::Prismatic => {
                    let c = bodies[child].center_of_mass();
                    bodies[child].add_force(w, true);
                    bodies[parent].add_force_at_point(-w, c, true);
                }
            }
        }
    }

    /// World poses of the links (model order).
    pub fn link_poses(&self, bodies: &RigidBodySet) -> Vec<Iso3> {
        self.links
            .iter()
            .map(|&h| pose_to_na(bodies[h].position()))
            .collect()
    }
}
