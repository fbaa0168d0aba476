//! What each robot knows before the run starts, built here and nowhere else: its id, the
//! leader, its neighbours, where it stands and how it grasps (localisation and Assumption 1),
//! its own robot and object models with Section 5's seeded errors, the leader's prior on the
//! human. Every draw comes from a named stream of [`crate::seeds`].

use rand::Rng;

use crate::control::agent::{Agent, RobotSetup};
use crate::control::graph::Graph;
use crate::control::robot_agent::RobotAgent;
use crate::scene::Scene;
use crate::team::{ObjectModel, RobotId, TeamModel, TeamState};

/// Every robot's belief.
pub fn beliefs(
    scene: &Scene,
    team: &TeamModel,
    initial: &TeamState,
    graph: &Graph,
    leader: RobotId,
) -> Vec<RobotSetup> {
    // The relay's horizon: the farthest robot's hops times each hop's ticks.
    let farthest = graph
        .hops_from(leader.0)
        .into_iter()
        .filter(|&h| h != usize::MAX)
        .max()
        .unwrap_or(0);
    let reference_horizon_ticks = (farthest * (scene.graph.delay_ticks + 1)) as u64;
    (0..team.robots())
        .map(|k| RobotSetup {
            id: RobotId(k),
            team_size: team.robots(),
            is_leader: RobotId(k) == leader,
            leader,
            neighbours: graph.neighbours[k].iter().map(|&j| RobotId(j)).collect(),
            reference_horizon_ticks,
            model: team.model.clone(),
            x_wr: team.placements[k],
            ee_body: team.ee_body,
            x_eh: team.x_eh(k),
            joint_friction: team.joint_friction,
            q_initial: initial.q[k].as_slice().to_vec(),
            object: object_model(scene, team, RobotId(k)),
            gravity: team.gravity,
            dt_s: scene.physics.dt_s,
        })
        .collect()
}

/// Robot `id`'s object model: the true one with uniform ±`team.object_model_error` on the
/// mass and each principal inertia ([`Stream::ObjectModel`](crate::seeds::Stream::ObjectModel)).
fn object_model(scene: &Scene, team: &TeamModel, id: RobotId) -> ObjectModel {
    let e = scene.team.object_model_error;
    let mut rng = crate::seeds::Stream::ObjectModel(id.0).rng(scene.seed);
    let mut factor = || {
        if e > 0.0 {
            1.0 + rng.random_range(-e..e)
        } else {
            1.0
        }
    };
    let spec = &team.object;
    let mut object = ObjectModel {
        mass_kg: spec.mass_kg,
        inertia: spec.inertia,
        com_in_h: -spec.human_point,
    };
    object.mass_kg *= factor();
    for k in 0..3 {
        object.inertia[(k, k)] *= factor();
    }
    object
}

/// The agent a robot runs, from its belief.
pub fn agent(scene: &Scene, belief: RobotSetup) -> Box<dyn Agent> {
    Box::new(RobotAgent::new(scene, belief))
}
