//! The `comanip` command line: run, check and benchmark scenes. In the library so that a
//! program that registers its own laws (`control::laws::register`) can offer the same
//! commands: examples/impedance does.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Context, bail};
use clap::{Args, Parser, Subcommand};

use comanip::record::{Live, Outputs};
use comanip::run::{RunOptions, RunStatus, run};
use comanip::scene::Scene;

#[derive(Parser)]
#[command(
    version,
    about = "Human multi-robot co-manipulation simulator (Lippi & Marino 2021)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Simulate a scene headless; writes run.rrd, metrics.csv and summary.json.
    Run {
        #[command(flatten)]
        run: RunArgs,
        /// Pace the ticks to the wall clock and report missed deadlines (with `--agents
        /// processes`/`external`: never wait for a late agent, hold its last torques).
        #[arg(long)]
        realtime: bool,
        #[command(flatten)]
        deploy: DeployArgs,
    },
    /// One robot's controller as a process, talking to the plant and its graph neighbours over
    /// Zenoh (what `run --agents processes` starts per robot; docs/deployment.md).
    Agent(AgentArgs),
    /// Run a scene in rapier and compare, every tick, its grasp wrenches with the analytic
    /// (Udwadia–Kalaba) ones at the same state and torques.
    Compare {
        #[command(flatten)]
        run: RunArgs,
    },
    /// Run a scene over a grid of values, in parallel on all cores: one folder per point and
    /// sweep.csv with every point's figures.
    Sweep {
        scene: PathBuf,
        /// A grid axis, e.g. --set-grid gains.r_v=0.1,1,10 (repeat for a product).
        #[arg(long = "set-grid", value_name = "KEY=V1,V2,…", required = true)]
        set_grid: Vec<String>,
        /// Overrides common to every point.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Output directory (default: runs/<scene name>-sweep).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Replace the files of a non-empty output directory.
        #[arg(long)]
        force: bool,
        /// Where the points run: `local` (this machine's cores) or `ray` (one Ray task per
        /// point, through the Python package: `python3 -m comanip sweep`, or $COMANIP_PYTHON).
        #[arg(long, value_enum, default_value_t = Backend::Local)]
        backend: Backend,
        /// The Ray cluster for `--backend ray` (e.g. `auto`, `ray://head:10001`; default: join
        /// the running one or start a local one).
        #[arg(long)]
        ray_address: Option<String>,
    },
    /// A scene over team sizes × graph families × seeds (docs/method.md, "What follows the
    /// network"): matrix.csv, matrix.md (the worst seed per cell against the limits) and
    /// matrix.png, one folder per run.
    Matrix {
        scene: PathBuf,
        /// Team sizes.
        #[arg(long, default_value = "2,3,4,5,6,8,10,12")]
        sizes: String,
        /// Graph families: line, ring, star, complete, tree (seeded random tree), random
        /// (seeded random connected graph).
        #[arg(long, default_value = "line,ring,star,complete,tree,random")]
        families: String,
        /// Seeds (each also seeds the random graphs).
        #[arg(long, default_value = "1,2,3,4")]
        seeds: String,
        /// Overrides common to every run (e.g. physics.engine=analytic).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Keep every run's recording and metrics.csv (the 172 runs of the default matrix
        /// write about 46 GB); without it each run keeps its summary.json only, whose figures
        /// are the same.
        #[arg(long)]
        record: bool,
        /// Output directory (default: runs/<scene name>-matrix).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Replace the files of a non-empty output directory.
        #[arg(long)]
        force: bool,
    },
    /// The paper's law against the baselines on one scene and the same seeds
    /// (docs/controllers.md): baselines.csv, baselines.md (internal wrench, tracking, human
    /// and control effort per law) and baselines.png, one folder per run.
    Baselines {
        scene: PathBuf,
        /// The laws (`team.law` values), the paper's first.
        #[arg(long, default_value = comanip::comparison::DEFAULT_LAWS)]
        laws: String,
        /// Seeds: every law runs at each.
        #[arg(long, default_value = "1,2,3")]
        seeds: String,
        /// Overrides common to every run (e.g. duration_s=5).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Output directory (default: runs/<scene name>-baselines).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Replace the files of a non-empty output directory.
        #[arg(long)]
        force: bool,
    },
    /// PNG figures like the paper's Figs. 7–16 from a run or a sweep directory.
    Report {
        dir: PathBuf,
        /// Where to write the figures (default: <dir>/figures).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Validate a scene and print it with every default resolved.
    Check {
        scene: PathBuf,
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// Measure µs per tick by phase and the real-time factor for N = 3, 6, 12.
    Bench(BenchArgs),
}

/// `comanip agent`'s arguments.
#[derive(Args)]
struct AgentArgs {
    scene: PathBuf,
    /// The robot, 1-based.
    #[arg(long)]
    robot: usize,
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// The run's id in the key expressions (the plant's `--run-id`).
    #[arg(long, default_value = "comanip")]
    run_id: String,
    /// The plant's endpoint(s), e.g. tcp/192.168.1.10:7447.
    #[arg(long, default_value = "tcp/127.0.0.1:7447")]
    connect: Vec<String>,
    /// Endpoints to listen on (none by default).
    #[arg(long)]
    listen: Vec<String>,
    /// Step as soon as the sensors arrive, on the messages in by then.
    #[arg(long)]
    realtime: bool,
    /// Wait this long for the plant's first tick [s].
    #[arg(long, default_value_t = 300.0)]
    wait_plant_s: f64,
    /// Exit when the plant is silent this long between two ticks [s].
    #[arg(long, default_value_t = 10.0)]
    plant_timeout_s: f64,
    /// Set by `run --agents processes`: the plant's process id (exit when it is gone).
    #[arg(long, hide = true)]
    parent_pid: Option<u32>,
    /// How it encodes its messages and replies: `postcard` or `json` (docs/deployment.md); it
    /// reads either.
    #[arg(long, value_enum, default_value_t = comanip::deploy::Wire::Postcard)]
    wire: comanip::deploy::Wire,
}

/// `comanip bench`'s arguments.
#[derive(Args)]
struct BenchArgs {
    /// Scene to start from.
    #[arg(default_value = "scenes/paper.toml")]
    scene: PathBuf,
    /// Simulated seconds per team size.
    #[arg(long, default_value_t = 5.0)]
    seconds: f64,
    /// Team sizes.
    #[arg(long, value_delimiter = ',', default_value = "3,6,12")]
    teams: Vec<usize>,
    /// Keep the recording on (as a normal run).
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    record: bool,
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// `in_process` (the phases' table) or `processes` (one agent process per robot over
    /// Zenoh, lock-step: ticks per second and the transport's share).
    #[arg(long, value_enum, default_value_t = AgentsArg::InProcess)]
    agents: AgentsArg,
    /// Also write the table as JSON (to compare two commits with a script).
    #[arg(long)]
    json: Option<PathBuf>,
}

/// Where `run`'s agents run.
#[derive(Args)]
struct DeployArgs {
    /// `in_process` (default), `processes` (one `comanip agent` child per robot over Zenoh on
    /// a Unix socket) or `external` (wait for agents started elsewhere, on `--listen`).
    #[arg(long, value_enum, default_value_t = AgentsArg::InProcess)]
    agents: AgentsArg,
    /// `external`: the endpoints the plant listens on.
    #[arg(long, default_value = "tcp/127.0.0.1:7447")]
    listen: Vec<String>,
    /// Endpoints the plant connects to (another Zenoh router); a Rerun address
    /// (`rerun+http://127.0.0.1:9876/proxy`) instead streams the recording to that viewer.
    #[arg(long)]
    connect: Vec<String>,
    /// The run's id in the key expressions (default: `comanip` for `external`, unique for
    /// `processes`).
    #[arg(long)]
    run_id: Option<String>,
    /// Lock-step: an agent that does not answer a tick within this stops the run [ms].
    #[arg(long, default_value_t = 100)]
    agent_timeout_ms: u64,
    /// `external`: how long to wait for every agent to join [s].
    #[arg(long, default_value_t = 120.0)]
    wait_agents_s: f64,
    /// How the plant encodes the sensors (and `processes` their agents everything):
    /// `postcard`, or `json` for agents in other languages (docs/deployment.md). Every
    /// process reads either.
    #[arg(long, value_enum, default_value_t = comanip::deploy::Wire::Postcard)]
    wire: comanip::deploy::Wire,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
#[clap(rename_all = "snake_case")]
enum AgentsArg {
    InProcess,
    Processes,
    External,
}

impl DeployArgs {
    fn agents(&self, realtime: bool) -> comanip::run::AgentsAt {
        use comanip::deploy::plant::{Launch, PlantOptions};
        let launch = match self.agents {
            AgentsArg::InProcess => return comanip::run::AgentsAt::InProcess,
            AgentsArg::Processes => Launch::Processes,
            AgentsArg::External => Launch::External {
                wait: std::time::Duration::from_secs_f64(self.wait_agents_s.max(0.0)),
            },
        };
        let default = PlantOptions::processes();
        comanip::run::AgentsAt::Processes(PlantOptions {
            run_id: self.run_id.clone().unwrap_or(match launch {
                Launch::Processes => default.run_id,
                Launch::External { .. } => "comanip".into(),
            }),
            listen: self.listen.clone(),
            connect: self.connect.clone(),
            realtime,
            timeout: std::time::Duration::from_millis(self.agent_timeout_ms),
            wire: self.wire,
            launch,
        })
    }
}

/// What `run` and `compare` share.
#[derive(Args)]
struct RunArgs {
    scene: PathBuf,
    /// Output directory (default: runs/<scene name>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Override the scene's duration [s].
    #[arg(long)]
    duration: Option<f64>,
    /// Override any scene key, e.g. --set team.n=6 --set graph.topology=ring.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Replace the files of a non-empty output directory.
    #[arg(long)]
    force: bool,
    /// Spawn the Rerun viewer (`rerun` on PATH) and stream the recording to it as it is
    /// written; run.rrd is written too. (`run --connect rerun+http://…/proxy` streams to a
    /// viewer already open.)
    #[arg(long)]
    viewer: bool,
    /// Set by `run --connect` with a Rerun URL.
    #[arg(skip)]
    viewer_url: Option<String>,
}

fn prepare_out_dir(dir: &Path, force: bool) -> anyhow::Result<()> {
    comanip::record::prepare_out_dir(
        dir,
        force,
        "pass --force to replace its files or --out to choose another",
    )
}

/// The command line on `std::env::args`; exits the process with status 1 on an error.
pub fn main() {
    if let Err(e) = real_main() {
        // The chain of causes, without a backtrace: errors here are the user's to read.
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

fn real_main() -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(
            // Zenoh's own session notes (open, close) only at warn: RUST_LOG=info shows them.
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| "info,zenoh=warn,zenoh_transport=warn".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    match cli.command {
        Command::Compare { run } => run_command(run, false, true, Default::default()),
        Command::Run {
            mut run,
            realtime,
            mut deploy,
        } => {
            // `--connect` takes Zenoh endpoints and, by its scheme, a Rerun viewer's address.
            let (viewers, zenoh): (Vec<String>, Vec<String>) = deploy
                .connect
                .drain(..)
                .partition(|e| e.starts_with("rerun"));
            deploy.connect = zenoh;
            if viewers.len() > 1 {
                bail!(
                    "--connect names {} Rerun viewers ({viewers:?}): give one",
                    viewers.len()
                );
            }
            run.viewer_url = viewers.into_iter().next();
            let agents = deploy.agents(realtime);
            run_command(run, realtime, false, agents)
        }
        Command::Agent(args) => agent_command(args),
        Command::Sweep {
            scene,
            set_grid,
            set,
            out,
            force,
            backend,
            ray_address,
        } => match backend {
            Backend::Local => sweep_command(&scene, &set_grid, &set, out, force),
            Backend::Ray => sweep_on_ray(&scene, &set_grid, &set, out, force, ray_address),
        },
        Command::Matrix {
            scene,
            sizes,
            families,
            seeds,
            set,
            record,
            out,
            force,
        } => {
            // Recording off unless asked, before the user's own overrides (which win).
            let mut all: Vec<String> = if record {
                vec![]
            } else {
                vec!["record.rrd=false".into(), "record.metrics=false".into()]
            };
            all.extend(set);
            matrix_command(&scene, &sizes, &families, &seeds, &all, out, force)
        }
        Command::Baselines {
            scene,
            laws,
            seeds,
            set,
            out,
            force,
        } => {
            let laws: Vec<String> = comanip::matrix::parse_list("--laws", &laws)?;
            let seeds: Vec<u64> = comanip::matrix::parse_list("--seeds", &seeds)?;
            let name = Scene::load(&scene, &set)?.name;
            let dir =
                out.unwrap_or_else(|| PathBuf::from("runs").join(format!("{name}-baselines")));
            prepare_out_dir(&dir, force)?;
            comanip::comparison::run_baselines(&scene, &laws, &seeds, &set, &dir)?;
            comanip::out!(
                "{}",
                std::fs::read_to_string(dir.join("baselines.md")).unwrap_or_default()
            );
            comanip::outln!(
                "wrote {} (and baselines.md, baselines.png)",
                dir.join("baselines.csv").display()
            );
            Ok(())
        }
        Command::Report { dir, out } => {
            for f in comanip::record::report::report(&dir, out.as_deref())? {
                comanip::outln!("wrote {}", f.display());
            }
            Ok(())
        }
        Command::Check { scene, set } => {
            let scene = Scene::load(&scene, &set)?;
            // Setting it up also checks the URDF, every grasp's reachability and the graph.
            let robot = comanip::setup::check(&scene)?;
            comanip::out!("{}", scene.to_toml());
            eprint!("{robot}");
            eprint!("{}", scene.engine_report());
            if let Some(report) = scene.network_report() {
                eprint!("{report}");
            }
            eprintln!(
                "{}: ok ({} robots, every grasp reachable)",
                scene.source, scene.team.n
            );
            Ok(())
        }
        Command::Bench(args) => bench_command(args),
    }
}

/// `comanip agent`: one robot's controller as a process.
fn agent_command(a: AgentArgs) -> anyhow::Result<()> {
    let scene = Scene::load(&a.scene, &a.set)?;
    if a.robot == 0 || a.robot > scene.team.n {
        bail!("--robot is 1-based: 1 to {}", scene.team.n);
    }
    let secs = |s: f64| std::time::Duration::from_secs_f64(s.max(0.0));
    let opts = comanip::deploy::agent::AgentOptions {
        run_id: a.run_id,
        connect: a.connect,
        listen: a.listen,
        realtime: a.realtime,
        wait_plant: secs(a.wait_plant_s),
        plant_timeout: secs(a.plant_timeout_s),
        parent: a.parent_pid,
        wire: a.wire,
    };
    comanip::deploy::agent::run_agent(&scene, comanip::team::RobotId(a.robot - 1), &opts)?;
    Ok(())
}

/// `comanip bench`.
fn bench_command(b: BenchArgs) -> anyhow::Result<()> {
    let agents = match b.agents {
        AgentsArg::InProcess => comanip::bench::BenchAgents::InProcess,
        AgentsArg::Processes => comanip::bench::BenchAgents::Processes,
        AgentsArg::External => bail!("bench --agents: in_process or processes"),
    };
    let opts = comanip::bench::BenchOptions {
        seconds: b.seconds,
        teams: b.teams,
        record: b.record,
        set: b.set,
        agents,
        json: b.json,
    };
    comanip::bench::run_bench(&b.scene, &opts)
}

/// `comanip sweep` on this machine's cores.
fn sweep_command(
    scene: &Path,
    set_grid: &[String],
    set: &[String],
    out: Option<PathBuf>,
    force: bool,
) -> anyhow::Result<()> {
    let grid: Vec<comanip::sweep::GridAxis> = set_grid
        .iter()
        .map(|g| comanip::sweep::GridAxis::parse(g))
        .collect::<anyhow::Result<_>>()?;
    let name = Scene::load(scene, set)?.name;
    let dir = out.unwrap_or_else(|| PathBuf::from("runs").join(format!("{name}-sweep")));
    prepare_out_dir(&dir, force)?;
    let results = comanip::sweep::run_sweep(scene, &grid, set, &dir)?;
    comanip::outln!(
        "{} points; table in {}",
        results.len(),
        dir.join("sweep.csv").display()
    );
    let failed: Vec<String> = results
        .iter()
        .filter(|(_, s)| s.status != RunStatus::Completed)
        .map(|(p, s)| format!("{} ({})", p.join(" "), s.status))
        .collect();
    if !failed.is_empty() {
        bail!(
            "{} of {} points did not complete: {}",
            failed.len(),
            results.len(),
            failed.join(", ")
        );
    }
    Ok(())
}

/// `comanip matrix`.
fn matrix_command(
    scene: &Path,
    sizes: &str,
    families: &str,
    seeds: &str,
    set: &[String],
    out: Option<PathBuf>,
    force: bool,
) -> anyhow::Result<()> {
    use comanip::matrix;
    let sizes: Vec<usize> = matrix::parse_list("--sizes", sizes)?;
    let families: Vec<matrix::Family> = matrix::parse_list("--families", families)?;
    let seeds: Vec<u64> = matrix::parse_list("--seeds", seeds)?;
    let name = Scene::load(scene, set)?.name;
    let dir = out.unwrap_or_else(|| matrix::default_out(&name));
    prepare_out_dir(&dir, force)?;
    let cases = matrix::cases(&sizes, &families, &seeds);
    let criteria = matrix::Criteria::default();
    let outcomes = matrix::run_matrix(scene, &cases, set, &dir, &criteria)?;
    let passing = outcomes.iter().filter(|o| o.missed.is_empty()).count();
    comanip::outln!(
        "{passing} of {} runs meet every limit; {} (table: matrix.md, figure: matrix.png)",
        outcomes.len(),
        dir.join("matrix.csv").display()
    );
    Ok(())
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum Backend {
    Local,
    Ray,
}

/// `comanip sweep --backend ray`: the Python package's sweep (`python3 -m comanip sweep`),
/// where Ray lives; the same arguments, the same `sweep.csv`.
fn sweep_on_ray(
    scene: &Path,
    grid: &[String],
    set: &[String],
    out: Option<PathBuf>,
    force: bool,
    ray_address: Option<String>,
) -> anyhow::Result<()> {
    let python = std::env::var("COMANIP_PYTHON").unwrap_or_else(|_| "python3".into());
    let found = std::process::Command::new(&python)
        .args(["-c", "import comanip, ray"])
        .output()
        .with_context(|| {
            format!("--backend ray runs {python} (set COMANIP_PYTHON to choose one)")
        })?;
    if !found.status.success() {
        bail!(
            "--backend ray needs the Python package and Ray in {python}: pip install ./python \
             ray (or set COMANIP_PYTHON); it said: {}",
            String::from_utf8_lossy(&found.stderr).trim()
        );
    }
    let mut cmd = std::process::Command::new(&python);
    cmd.args(["-m", "comanip", "sweep"]).arg(scene);
    for g in grid {
        cmd.arg("--set-grid").arg(g);
    }
    for o in set {
        cmd.arg("--set").arg(o);
    }
    if let Some(o) = out {
        cmd.arg("--out").arg(o);
    }
    if force {
        cmd.arg("--force");
    }
    cmd.args(["--backend", "ray"]);
    if let Some(a) = ray_address {
        cmd.args(["--ray-address", &a]);
    }
    let status = cmd
        .status()
        .with_context(|| format!("running {python} -m comanip"))?;
    if !status.success() {
        bail!("the Ray sweep failed ({status})");
    }
    Ok(())
}

fn run_command(
    args: RunArgs,
    realtime: bool,
    compare: bool,
    agents: comanip::run::AgentsAt,
) -> anyhow::Result<()> {
    let RunArgs {
        scene,
        out,
        duration,
        mut set,
        force,
        viewer,
        viewer_url,
    } = args;
    let live = match (viewer, viewer_url) {
        (true, Some(_)) => {
            bail!("--viewer spawns a viewer and --connect rerun+… names one: give one")
        }
        (true, None) => Some(Live::Spawn),
        (false, Some(url)) => Some(Live::Connect(url)),
        (false, None) => None,
    };
    if live.is_some() {
        // A viewer watches the recording: make it whatever the scene says.
        set.push("record.rrd=true".into());
    }
    if let Some(d) = duration {
        set.push(format!("duration_s={d}"));
    }
    let scene = Scene::load(&scene, &set)?;
    let dir = out.unwrap_or_else(|| PathBuf::from("runs").join(&scene.name));
    prepare_out_dir(&dir, force)?;
    let mut outputs = Outputs::new(&dir, scene.record.rrd, scene.record.metrics);
    outputs.live = live;
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    // Ctrl-C stops at the next tick so the recording is closed properly.
    ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed))
        .context("installing the Ctrl-C handler")?;
    let opts = RunOptions {
        realtime,
        progress: std::io::stderr().is_terminal(),
        stop: Some(stop),
        compare,
        agents,
    };
    tracing::info!(
        "running {} ({} robots, {} s) into {}",
        scene.name,
        scene.team.n,
        scene.duration_s,
        dir.display()
    );
    let s = run(&scene, &outputs, &opts)?;
    comanip::outln!(
        "{}: {} ticks ({:.3} s simulated) in {:.2} s wall, {:.1}x real time; max grasp separation {:.2e} m; object moved {:.2e} m",
        s.status,
        s.ticks,
        s.sim_time_s,
        s.wall_time_s,
        s.real_time_factor,
        s.max_grasp_separation_m,
        s.max_object_displacement_m
    );
    comanip::outln!("wrote {}", dir.display());
    if let Some(c) = &s.compare {
        comanip::outln!(
            "rapier vs analytic, worst grasp (relative to its RMS wrench): force RMS {:.2e}, max {:.2e}; moment at Σ_h RMS {:.2e}, max {:.2e}; moment at the grasp RMS {:.2e}, max {:.2e}; internal RMS {:.3e} N",
            c.compare_force_rms_rel,
            c.compare_force_max_rel,
            c.compare_moment_rms_rel,
            c.compare_moment_max_rel,
            c.compare_grasp_moment_rms_rel,
            c.compare_grasp_moment_max_rel,
            c.compare_internal_rms_N
        );
    }
    match s.status {
        RunStatus::Failed => bail!("run failed: {}", s.error.unwrap_or_default()),
        RunStatus::Interrupted => bail!(
            "run interrupted at t = {:.3} s; outputs are readable",
            s.sim_time_s
        ),
        RunStatus::Completed => Ok(()),
    }
}
