//! What each robot knows before the run starts, built here and nowhere else: its id, the
//! leader, its neighbours, where it stands and how it grasps (localisation and Assumption 1),
//! its own robot and object models with Section 5's seeded errors, the leader's prior on the
//! human. Every draw comes from a named stream of [`crate::seeds`].

use rand::Rng;
use rand_distr::{Distribution, Normal};

use crate::control::adaptive::perturbed_model;
use crate::control::agent::{Agent, Belief, Oracle};
use crate::control::graph::Graph;
use crate::control::robot_agent::{AgentParams, RobotAgent};
use crate::model::human::HumanModel;
use crate::scene::Scene;
use crate::seeds::Stream;
use crate::team::{ObjectModel, RobotId, TeamModel, TeamState};

/// Robot `k`'s belief (each robot's draws are its own streams: building one robot's belief
/// alone gives what building the team's gives it).
pub fn belief(
    scene: &Scene,
    team: &TeamModel,
    initial: &TeamState,
    graph: &Graph,
    leader: RobotId,
    k: usize,
) -> Belief {
    // The relay's horizon: the farthest robot's hops times each hop's ticks.
    let farthest = graph
        .hops_from(leader.0)
        .into_iter()
        .filter(|&h| h != usize::MAX)
        .max()
        .unwrap_or(0);
    let reference_horizon_ticks =
        crate::control::network::relay_horizon_ticks(farthest, scene.graph.delay_ticks + 1) as u64;
    Belief {
        id: RobotId(k),
        team_size: team.robots(),
        is_leader: RobotId(k) == leader,
        leader,
        neighbours: graph.neighbours[k].iter().map(|&j| RobotId(j)).collect(),
        reference_horizon_ticks,
        sum_tree: crate::control::wrench_tree::SumTree::of(
            graph,
            leader.0,
            k,
            scene.graph.delay_ticks as u64 + 1,
        ),
        model: team.model(k).clone(),
        dynamics_estimate: perturbed_model(
            team.model(k),
            scene.gains.robot_model_error,
            &mut Stream::RobotModel(k).rng(scene.seed),
        ),
        x_wr: team.placements[k],
        ee_body: team.ee_body(k),
        x_eh: team.x_eh(k),
        joint_friction: team.joint_friction,
        q_initial: initial.q[k].as_slice().to_vec(),
        object: object_model(scene, team, RobotId(k)),
        human_prior: (RobotId(k) == leader).then(|| human_prior(scene)),
        gravity: team.gravity,
        dt_s: scene.physics.dt_s,
    }
}

/// Robot `id`'s object model: the true one with uniform ±`team.object_model_error` on the
/// mass and each principal inertia ([`Stream::ObjectModel`](crate::seeds::Stream::ObjectModel)).
fn object_model(scene: &Scene, team: &TeamModel, id: RobotId) -> ObjectModel {
    let e = scene.team.object_model_error;
    let mut rng = Stream::ObjectModel(id.0).rng(scene.seed);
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

/// The leader's prior on π_h: the true π_h(0) with N(0, σ·|π_h,i|) on each entry,
/// σ = `human.initial_estimate_error` ([`Stream::HumanPrior`], Section 5).
pub fn human_prior(scene: &Scene) -> [f64; 9] {
    let truth = HumanModel {
        spec: scene.human.clone(),
    }
    .parameters(0.0);
    let mut rng = Stream::HumanPrior.rng(scene.seed);
    std::array::from_fn(|i| {
        let sd = scene.human.initial_estimate_error * truth[i].abs();
        truth[i]
            + if sd > 0.0 {
                Normal::new(0.0, sd).map_or(0.0, |n| n.sample(&mut rng))
            } else {
                0.0
            }
    })
}

/// The controllers' parameters of a scene for a robot (its hold gains are its own).
pub fn agent_params(scene: &Scene, robot: &super::robot::RobotSpec) -> AgentParams {
    let g = &scene.gains;
    AgentParams {
        low_level: scene.team.low_level,
        leader_layer: scene.team.leader_layer,
        trajectory: scene.trajectory.clone(),
        hold: robot.hold.clone(),
        wrench: g.wrench.clone(),
        follower: g.follower.clone(),
        adaptive: crate::control::adaptive::AdaptiveGains {
            kappa: Some(robot.kappa),
            null_damping: Some(robot.null_damping),
            k_p: Some(robot.k_p),
            ..g.adaptive.clone()
        },
        leader: g.leader.clone(),
    }
}

/// What the scene's diagnostics let the agents read of the truth (the scripted human).
pub fn oracle(scene: &Scene) -> Oracle {
    let human = || HumanModel {
        spec: scene.human.clone(),
    };
    Oracle {
        human_force: scene.gains.leader_true_human_force.then(human),
        lqt_human: scene.gains.lqt_true_human.then(human),
    }
}

/// The agent a robot runs: its parameters and its belief, and the scene's oracle.
pub fn agent(params: &AgentParams, belief: Belief, oracle: Oracle) -> Box<dyn Agent> {
    Box::new(RobotAgent::new(params, belief, oracle))
}
