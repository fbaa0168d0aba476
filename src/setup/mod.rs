//! From a scene to the run's parts (docs/architecture.md, "Principles"): the true team and its
//! world, the communication graph (built here, once), what each robot knows ([`belief`]) and its
//! agent, and the bus. The only layer that reads both the scene and the truth: below it the world,
//! the controllers and the analytic engine know nothing of scene files, and the agents nothing of
//! the truth.
//!
//! Everything a scene can get wrong that needs the URDF or the graph is refused here, naming
//! the key: the tool frame, the per-joint vectors, the reachability of every grasp (IK), the
//! graph's connectivity and the followers' observer on it.

pub mod belief;
pub mod placement;
pub mod robot;

use crate::analytic::integrator::AnalyticSim;
use crate::control::agent::Agent;
use crate::control::bus::Bus;
use crate::control::graph::Graph;
use crate::control::trajectory_observer;
use crate::math::pose_xyz_rpy;
use crate::model::human::HumanModel;
use crate::scene::{Scene, SceneError};
use crate::team::{ObjectSpec, RobotId, TeamModel, TeamState, cylinder_inertia};
use crate::world::{Engine, RapierEngine, Solver, World, WorldModel};
use robot::RobotSpec;

/// A scene, set up: the world with its truth, the agents, the bus between them.
pub struct Setup {
    pub world: World,
    pub agents: Vec<Box<dyn Agent>>,
    pub bus: Bus,
    /// The leader.
    pub leader: RobotId,
}

/// Sets a scene up; fails naming the key when the URDF, the graph or a grasp does not fit it.
pub fn build(scene: &Scene) -> Result<Setup, SceneError> {
    let (team, initial, robots, gain_notes) = team_and_robots(scene)?;
    for note in &gain_notes {
        tracing::warn!("{}: {note}", scene.source);
    }
    // Each URDF's notes once.
    let mut told: Vec<&str> = vec![];
    for robot in &robots {
        if told.contains(&robot.source.as_str()) {
            continue;
        }
        told.push(&robot.source);
        for note in &robot.notes {
            tracing::warn!("{}: {note}", robot.source);
        }
    }
    let leader = scene.leader();
    let graph = graph(scene, leader)?;
    let world = World::new(
        WorldModel {
            team: team.clone(),
            human: HumanModel {
                spec: scene.human.clone(),
            },
            dt: scene.physics.dt_s,
        },
        initial.clone(),
        engine(scene, &team, &initial),
    );
    let oracle = belief::oracle(scene);
    let agents = (0..team.robots())
        .map(|k| {
            let b = belief::belief(scene, &team, &initial, &graph, leader, k);
            robot_law(scene, &robots[k], k, b, &oracle)
        })
        .collect::<Result<_, _>>()?;
    let bus = Bus::new(
        graph,
        scene.graph.delay_ticks,
        scene.graph.loss_probability,
        scene.seed,
    );
    Ok(Setup {
        world,
        agents,
        bus,
        leader,
    })
}

/// Robot `k`'s law (`team.law`, or its `[[team.robots]]` entry's): the paper's agent, or a
/// registered law built from its belief, the scene's `[laws.<name>]` table and the robot's
/// resolved gains; a law's refusal of its parameters is named under `laws.<name>`. (Under the
/// centralized law the paper's agents are built and not stepped: its host replaces them.)
fn robot_law(
    scene: &Scene,
    robot: &RobotSpec,
    k: usize,
    belief: crate::control::agent::Belief,
    oracle: &crate::control::agent::Oracle,
) -> Result<Box<dyn Agent>, SceneError> {
    use crate::control::laws;
    let (law, key) = law_of(scene, k);
    let paper = belief::agent_params(scene, robot);
    if paper_agent(&law) {
        return Ok(belief::agent(&paper, belief, oracle.clone()));
    }
    let fail = |key: &str, msg: String| SceneError::new(&scene.source, key, msg);
    let gains = laws::RobotGains {
        kappa: robot.kappa,
        k_s: scene.gains.adaptive.k_s,
        k_p: robot.k_p,
        null_damping: robot.null_damping,
        hold_kp: robot.hold.kp.clone(),
        hold_kd: robot.hold.kd.clone(),
    };
    let empty = toml::Table::new();
    let input = laws::LawInput {
        belief: &belief,
        params: scene.laws.get(&law).unwrap_or(&empty),
        trajectory: &scene.trajectory,
        gains: &gains,
        paper: &paper,
        oracle,
    };
    // (scene::validate refused a name the process does not know)
    if laws::builder(&law).is_none() && law != laws::IMPEDANCE {
        return Err(fail(
            &key,
            format!("no law named {law:?}; the laws: {:?}", laws::names()),
        ));
    }
    build_law(&law, &input).map_err(|e| fail(&format!("laws.{law}"), e))
}

/// The law `name` (a built-in or a registered one) of the robot `input` describes: what a
/// law that hands some robots to another law builds them with (the Python binding's).
pub fn build_law(
    name: &str,
    input: &crate::control::laws::LawInput,
) -> Result<Box<dyn Agent>, String> {
    use crate::control::laws;
    if paper_agent(name) {
        return Ok(belief::agent(
            input.paper,
            input.belief.clone(),
            input.oracle.clone(),
        ));
    }
    if name == laws::IMPEDANCE {
        return crate::baselines::impedance::Impedance::new(input)
            .map(|a| Box::new(a) as Box<dyn Agent>);
    }
    let build = laws::builder(name)
        .ok_or_else(|| format!("no law named {name:?}; the laws: {:?}", laws::names()))?;
    build(input)
}

/// Robot `k`'s law and the key that names it: its `[[team.robots]]` entry's, else `team.law`.
fn law_of(scene: &Scene, k: usize) -> (String, String) {
    match scene.team.robots.get(k).and_then(|r| r.law.clone()) {
        Some(law) => (law, format!("team.robots[{k}].law")),
        None => (scene.team.law.clone(), "team.law".to_owned()),
    }
}

/// The law runs the paper's agent: the paper's own, or the agents the centralized host
/// replaces (built, not stepped).
fn paper_agent(law: &str) -> bool {
    law == crate::control::laws::PAPER || law == crate::control::laws::CENTRALIZED
}

/// The scene's engine (`physics.*`), built at the team's initial state.
fn engine(scene: &Scene, team: &TeamModel, initial: &TeamState) -> Box<dyn Engine> {
    match scene.physics.engine {
        crate::scene::Engine::Rapier => Box::new(RapierEngine::new(team, initial, solver(scene))),
        crate::scene::Engine::Analytic => Box::new(AnalyticSim::new(scene.physics.dt_s)),
    }
}

/// rapier's settings from `physics.*`.
pub fn solver(scene: &Scene) -> Solver {
    let p = &scene.physics;
    let sweeps = p.joint_sweeps.resolve(scene.team.n);
    Solver {
        dt_s: p.dt_s,
        substeps: p.substeps,
        pgs_iterations: p.pgs_iterations,
        implicit_coriolis: p.coriolis == crate::scene::Coriolis::Implicit,
        symmetric_joint_sweeps: sweeps == crate::scene::JointSweeps::Symmetric,
        exact_grasp_solve: sweeps == crate::scene::JointSweeps::Exact,
    }
}

/// Robot `robot`'s agent and belief alone, exactly as [`build`] makes them for the whole team
/// (an agent in its own process builds itself with this; no world is built).
pub fn agent_of(
    scene: &Scene,
    robot: RobotId,
) -> Result<(Box<dyn Agent>, crate::control::agent::Belief), SceneError> {
    if robot.0 >= scene.team.n {
        return Err(SceneError::new(
            &scene.source,
            "team.n",
            format!("robot {} is not in a team of {}", robot.0 + 1, scene.team.n),
        ));
    }
    let (team, initial, specs, _) = team_and_robots(scene)?;
    let leader = scene.leader();
    let graph = graph(scene, leader)?;
    let belief = belief::belief(scene, &team, &initial, &graph, leader, robot.0);
    let agent = robot_law(
        scene,
        &specs[robot.0],
        robot.0,
        belief.clone(),
        &belief::oracle(scene),
    )?;
    Ok((agent, belief))
}

/// Every refusal [`build`] can give, without building the world: the URDF fits the scene,
/// every grasp is reachable, the graph is connected and its observer stable, and each law
/// accepts its `[laws.<name>]` table (a registered or baseline law is built and dropped).
/// Returns what `comanip check` says of the robot ([`RobotSpec::report`]).
pub fn check(scene: &Scene) -> Result<String, SceneError> {
    let (team, initial, robots, notes) = team_and_robots(scene)?;
    let leader = scene.leader();
    let graph = graph(scene, leader)?;
    // A law reads its `[laws.<name>]` table when it is built: build the ones that do.
    let oracle = belief::oracle(scene);
    for (k, robot) in robots.iter().enumerate() {
        if !paper_agent(&law_of(scene, k).0) {
            let b = belief::belief(scene, &team, &initial, &graph, leader, k);
            robot_law(scene, robot, k, b, &oracle)?;
        }
    }
    if scene.team.law == crate::control::laws::CENTRALIZED {
        let empty = toml::Table::new();
        let params = scene.laws.get(&scene.team.law).unwrap_or(&empty);
        crate::control::laws::CentralizedGains::from_table(params)
            .map_err(|e| SceneError::new(&scene.source, "laws.centralized", e))?;
    }
    // One report when every robot is the same; each robot's otherwise.
    let reports: Vec<String> = robots.iter().map(RobotSpec::report).collect();
    let notes: String = notes.iter().map(|n| format!("gains: {n}\n")).collect();
    Ok(notes
        + &if reports.iter().all(|r| *r == reports[0]) {
            reports[0].clone()
        } else {
            reports
                .iter()
                .enumerate()
                .map(|(k, r)| format!("robot {}: {r}", k + 1))
                .collect()
        })
}

/// The true team of a scene and its initial state: the URDF, the object, where each robot
/// stands and its joints from IK.
pub fn team(scene: &Scene) -> Result<(TeamModel, TeamState), SceneError> {
    team_and_robots(scene).map(|(team, initial, _, _)| (team, initial))
}

/// [`team`], the robots it is made of, and what [`loop_gains`] noted.
#[allow(clippy::type_complexity)]
fn team_and_robots(
    scene: &Scene,
) -> Result<(TeamModel, TeamState, Vec<RobotSpec>, Vec<String>), SceneError> {
    let mut robots = robot::robots(scene)?;
    let o = &scene.object;
    let x_wo = pose_xyz_rpy(o.position_m, o.rpy_rad);
    let placements = placement::place_robots(scene, &robots, &x_wo)?;
    let initial = TeamState {
        q: placements
            .iter()
            .map(|p| nalgebra::DVector::from_column_slice(&p.q0))
            .collect(),
        qd: robots
            .iter()
            .map(|r| nalgebra::DVector::zeros(r.model.ndof()))
            .collect(),
        x_wo,
        v_o: Default::default(),
        w_o: Default::default(),
    };
    let team = TeamModel {
        gravity: robots[0].model.gravity,
        placements: placements.iter().map(|p| p.x_wr).collect(),
        ee_bodies: robots.iter().map(|r| r.ee_body).collect(),
        grasp_frames: placements
            .iter()
            .zip(&robots)
            .map(|(p, r)| (r.x_eg, p.x_og))
            .collect(),
        object: ObjectSpec {
            mass_kg: o.mass_kg,
            inertia: cylinder_inertia(o.mass_kg, o.radius_m, o.height_m),
            human_point: scene.human.grasp_point_m.into(),
        },
        joint_friction: scene.physics.joint_friction,
        models: robots.iter().map(|r| r.model.clone()).collect(),
    };
    let notes = loop_gains(scene, &team, &initial, &mut robots);
    Ok((team, initial, robots, notes))
}

/// The adaptive law's κ, tracking gain k_p and null-space damping d₀ of each robot
/// (docs/robots.md, "Derived gains"): the inertias its feedbacks drive at the initial grasp,
/// and from them each gain the scene leaves unset. Returns a note for each gain the scene sets past its bound.
fn loop_gains(
    scene: &Scene,
    team: &TeamModel,
    initial: &TeamState,
    robots: &mut [RobotSpec],
) -> Vec<String> {
    use crate::model::derive;
    let (g, dt, n) = (&scene.gains.adaptive, scene.physics.dt_s, robots.len());
    // The object at Σ_h, world axes, and each robot's share of it.
    let r_wo = initial.x_wo.rotation.to_rotation_matrix();
    let share = derive::object_share(
        team.object.mass_kg,
        &(r_wo * -team.object.human_point),
        &(r_wo * team.object.inertia * r_wo.transpose()),
        n,
    );
    let inertias: Vec<_> = robots
        .iter()
        .enumerate()
        .map(|(k, robot)| {
            derive::loop_inertias(
                &robot.model,
                &team.placements[k],
                initial.q[k].as_slice(),
                robot.ee_body,
                &team.x_eh(k),
                &share,
            )
        })
        .collect();
    let mut notes = vec![];
    // A singular grasp has no operational-space inertia: the caps, as without a derivation.
    let every: Option<Vec<_>> = inertias.iter().copied().collect();
    let m_task = every.as_deref().map(derive::team_task_inertia);
    let kappa = match (g.kappa, m_task.map(|m| m.0)) {
        (Some(kappa), Some(m)) => {
            let a = derive::task_gain_per_tick(kappa, g.k_s, n, m, dt);
            if a > 1.0 {
                notes.push(format!(
                    "gains.kappa = {kappa}: the team's task-space feedback changes the closed \
                     chain's velocity by {a:.2} of itself a tick (dt·N·(K_s + κ)/{m:.4}); past 1 \
                     it rings and past 2 it diverges. Unset, κ is derived: {:.1}",
                    derive::kappa(g.k_s, n, m, dt)
                ));
            }
            kappa
        }
        (Some(kappa), None) => kappa,
        (None, Some(m)) => derive::kappa(g.k_s, n, m, dt),
        (None, None) => derive::KAPPA_CAP,
    };
    let k_p = match (g.k_p, m_task) {
        (Some(k_p), _) => k_p,
        (None, Some((_, m_max))) => derive::k_p(kappa, g.k_s, n, m_max),
        (None, None) => derive::K_P_TABLE2,
    };
    for (k, robot) in robots.iter_mut().enumerate() {
        robot.kappa = kappa;
        robot.k_p = k_p;
        if g.kappa.is_none() {
            robot.derived.push("gains.kappa");
        }
        if g.k_p.is_none() {
            robot.derived.push("gains.k_p");
        }
        let null = inertias[k].map(|l| l.null);
        robot.null_damping = match (g.null_damping, null) {
            (Some(d), Some(m)) => {
                let a = dt * d / m;
                if a > 10.0 * derive::NULL_GAIN_PER_TICK {
                    notes.push(format!(
                        "gains.null_damping = {d}: robot {}'s null-space damping changes its \
                         self-motion by {a:.2} of itself a tick (dt·d₀/{m:.4}); three iiwa \
                         saturate at 0.57. Unset, it is derived: {:.2}",
                        k + 1,
                        derive::null_damping(m, dt)
                    ));
                }
                d
            }
            (Some(d), None) => d,
            (None, Some(m)) => derive::null_damping(m, dt),
            (None, None) => derive::NULL_DAMPING_CAP,
        };
        if g.null_damping.is_none() {
            robot.derived.push("gains.null_damping");
        }
    }
    notes
}

/// The communication graph of a scene (the only place it is built), connected, and, when the
/// followers run (39), that observer on it stable under explicit integration and not too slow.
pub fn graph(scene: &Scene, leader: RobotId) -> Result<Graph, SceneError> {
    let fail = |key: &str, msg: String| SceneError::new(&scene.source, key, msg);
    let g = &scene.graph;
    let graph = Graph::from_spec(g.topology, &g.edges, scene.team.n, leader.0)
        .map_err(|(key, msg)| fail(&key, msg))?;
    let gains = &scene.gains.follower;
    // (39)'s conditions bind only where (39) runs: the relay has none.
    if gains.follower_observer != trajectory_observer::FollowerObserver::FiniteTime {
        return Ok(graph);
    }
    // The followers' observer (39) is integrated explicitly: its fastest mode, μ₁ λ_max(H) k₃,
    // must stay well inside the explicit-Euler limit 2/dt.
    let (lmin, lmax) = graph.pinned_laplacian_range(leader.0);
    let k3 = trajectory_observer::triple_integrator_p_inv(gains.observer_bandwidth)[(2, 2)];
    let h = scene.physics.dt_s / trajectory_observer::SUBSTEPS as f64;
    let fastest = gains.mu1 * lmax * k3 * h;
    if fastest > 1.5 {
        return Err(fail(
            "gains.observer_bandwidth",
            format!(
                "the followers' observer would be unstable at its substep {h} s: μ₁·λ_max(H)·k₃·h = {fastest:.2} > 1.5 \
                 (λ_max(H) = {lmax:.2} for this graph); lower gains.observer_bandwidth or gains.mu1"
            ),
        ));
    }
    if gains.mu1 * lmin < 0.5 {
        return Err(fail(
            "gains.mu1",
            format!(
                "μ₁·λ_min(H) = {:.3} < 0.5: the followers' observer (39) is not guaranteed to converge",
                gains.mu1 * lmin
            ),
        ));
    }
    Ok(graph)
}
