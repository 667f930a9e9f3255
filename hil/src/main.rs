//! `gpmp-hil`: the simulated world of the thesis's study and its experiments.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand, ValueEnum};
use gpmp_core::planner::Scratch;
use gpmp_core::study::Size;
use gpmp_hil::experiment::{run_study, write_outputs, StudyConfig};
use gpmp_hil::picture::write_belief_png;
use gpmp_hil::scene::Scene;
use gpmp_hil::sim::{check_coverage, run_episode, EpisodeConfig, Method, World};
use gpmp_hil::study::random_scene;
use gpmp_hil::{CELLS, RAYS};
use rand::SeedableRng;

#[derive(Parser)]
#[command(
    name = "gpmp-hil",
    version,
    about = "gpmp's simulated world: the singulation study of the thesis (4.2) and single scenes"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Clone, Copy, ValueEnum)]
enum SizeArg {
    Large,
    Small,
}

impl From<SizeArg> for Size {
    fn from(s: SizeArg) -> Size {
        match s {
            SizeArg::Large => Size::Large,
            SizeArg::Small => Size::Small,
        }
    }
}

#[derive(clap::Args, Clone)]
struct TaskArgs {
    /// Singulation distance e_s (m).
    #[arg(long, default_value_t = 0.05)]
    e_s: f32,
    /// Weight β (per voxel): of the revealed volume for singulation (default 1), of
    /// R_visibility for groceries (default 0.002).
    #[arg(long)]
    beta: Option<f32>,
    /// Groceries only: weight α of C_table, the occluded voxels (default 0.01).
    #[arg(long)]
    alpha: Option<f32>,
    /// Occluded voxels below which the scene counts as known.
    #[arg(long, default_value_t = 5)]
    v_max_unknown: u32,
    /// Standard deviation of the placement error in x and y (m).
    #[arg(long, default_value_t = 0.005)]
    place_sigma: f32,
    /// Obstacle dilation before placement (cells).
    #[arg(long, default_value_t = 1)]
    margin: u8,
    /// Actions after which a run counts as unsolved.
    #[arg(long, default_value_t = 100)]
    max_actions: usize,
    /// GPMP takes the first of equally rewarded actions (deterministic) instead of a random one.
    #[arg(long)]
    ties_first: bool,
    /// Plan and execute every pick-and-place with the arm (on), or assume every action can be
    /// carried out (off: the thesis's idealised study).
    #[arg(long, value_enum, default_value = "off")]
    kinematics: OnOff,
    /// See the world through the simulated camera — rendered noisy frames, segmentation and
    /// Algorithm 3's update after each action — instead of the true objects.
    #[arg(long)]
    perception: bool,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum TaskKind {
    /// Singulation (3.7).
    Singulation,
    /// Put away groceries (3.8).
    Groceries,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum OnOff {
    On,
    Off,
}

impl TaskArgs {
    /// The episode of the singulation task (`--alpha` belongs to groceries).
    fn episode(&self) -> Result<EpisodeConfig> {
        if self.alpha.is_some() {
            bail!("--alpha: a weight of the groceries task (use --task groceries)");
        }
        self.any_episode()
    }

    /// The episode settings and (α, β) of the groceries task.
    fn groceries(&self) -> Result<(EpisodeConfig, f32, f32)> {
        let e = Self {
            beta: None,
            alpha: None,
            ..self.clone()
        }
        .any_episode()?;
        let defaults = gpmp_core::grocery_scene::task(0);
        let (alpha, beta) = (
            self.alpha.unwrap_or(defaults.alpha),
            self.beta.unwrap_or(defaults.beta),
        );
        for (name, w) in [("--alpha", alpha), ("--beta", beta)] {
            if !(w.is_finite() && w >= 0.0) {
                bail!("{name}: must be finite and not negative (got {w})");
            }
        }
        if e.kinematics || e.perception {
            bail!("groceries: runs as the idealised study (no --kinematics on, no --perception)");
        }
        Ok((e, alpha, beta))
    }

    fn any_episode(&self) -> Result<EpisodeConfig> {
        if !(self.e_s.is_finite() && self.e_s > 0.0) {
            bail!(
                "--e-s: must be a finite positive distance (got {})",
                self.e_s
            );
        }
        let beta = self.beta.unwrap_or(1.0);
        if !(beta.is_finite() && beta >= 0.0) {
            bail!("--beta: must be finite and not negative (got {beta})");
        }
        if !(self.place_sigma.is_finite() && self.place_sigma >= 0.0) {
            bail!(
                "--place-sigma: must be finite and not negative (got {})",
                self.place_sigma
            );
        }
        if self.max_actions == 0 {
            bail!("--max-actions: must be at least 1");
        }
        let mut e = EpisodeConfig::default();
        e.task.e_s = self.e_s;
        e.task.beta = beta;
        e.task.v_max_unknown = self.v_max_unknown;
        e.place_sigma = self.place_sigma;
        e.planner.margin_cells = self.margin;
        e.max_actions = self.max_actions;
        e.ties_first = self.ties_first;
        e.kinematics = self.kinematics == OnOff::On;
        Ok(e.with_perception(self.perception))
    }
}

/// Which of the study's scenes (4.2): a function of size, object count, index and seed.
#[derive(clap::Args, Clone, Copy)]
struct StudySceneArgs {
    #[arg(long, value_enum, default_value = "large")]
    size: SizeArg,
    /// Objects in a study scene (1 to 6).
    #[arg(long, default_value_t = 6)]
    objects: usize,
    /// Seed of the scene (as in the experiment).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Which of the study's scenes for this size and count.
    #[arg(long, default_value_t = 0)]
    index: usize,
}

impl StudySceneArgs {
    fn scene(&self) -> Result<Scene> {
        random_scene(self.size.into(), self.objects, self.index, self.seed)
    }
}

/// A study scene, or a scene file instead.
#[derive(clap::Args, Clone)]
struct SceneArgs {
    #[command(flatten)]
    study: StudySceneArgs,
    /// Read the scene from a TOML scene file instead.
    #[arg(long)]
    scene: Option<PathBuf>,
}

impl SceneArgs {
    /// The same scene as arguments of another `gpmp-hil` command.
    fn to_args(&self) -> Vec<String> {
        match &self.scene {
            Some(p) => vec!["--scene".into(), p.display().to_string()],
            None => {
                let s = &self.study;
                let size = match s.size {
                    SizeArg::Large => "large",
                    SizeArg::Small => "small",
                };
                [
                    "--size",
                    size,
                    "--objects",
                    &s.objects.to_string(),
                    "--index",
                    &s.index.to_string(),
                    "--seed",
                    &s.seed.to_string(),
                ]
                .map(String::from)
                .to_vec()
            }
        }
    }

    fn load(&self) -> Result<Scene> {
        match &self.scene {
            Some(p) => Scene::from_file(p),
            None => self.study.scene(),
        }
    }
}

#[derive(Subcommand)]
enum Cmd {
    /// The arm's joints and gripper as simulated CiA 402 drives on a CAN interface, and the
    /// world that answers them (published for `gpmp-hil camera`). Stops on SIGINT/SIGTERM.
    Drives {
        /// The adapter's robot.toml (axes, node ids, the arm).
        #[arg(long)]
        config: PathBuf,
        #[command(flatten)]
        scene: SceneArgs,
        /// CAN interface.
        #[arg(long, default_value = "vcan0")]
        can: String,
        /// iceoryx2 service of the world state.
        #[arg(long, default_value = gpmp_hil::world_link::WORLD_SERVICE)]
        world_service: String,
        /// Write the final world (objects, grasps, collisions) here as JSON on exit.
        #[arg(long)]
        report: Option<PathBuf>,
        /// Inject a fault, counted from the arm's first move: silent:D@T+S, emcy:D@T[:CODE],
        /// garbage@T[:N] (D: axis index, T and S in seconds). Repeatable.
        #[arg(long)]
        fault: Vec<String>,
    },
    /// A camera driver: renders the world of `gpmp-hil drives` (or replays recorded PNGs) and
    /// publishes depth frames over iceoryx2 in the adapter's frame type.
    Camera {
        /// The adapter's robot.toml (camera and its service).
        #[arg(long)]
        config: PathBuf,
        #[command(flatten)]
        scene: SceneArgs,
        /// iceoryx2 service of the world state.
        #[arg(long, default_value = gpmp_hil::world_link::WORLD_SERVICE)]
        world_service: String,
        /// Frames per second at most.
        #[arg(long, default_value_t = 30.0)]
        rate: f32,
        /// Publish the 16-bit PNG depth frames of this folder (name order, looped) instead.
        #[arg(long)]
        replay: Option<PathBuf>,
        /// Seed of the sensor noise.
        #[arg(long, default_value_t = 1)]
        noise_seed: u64,
        /// Stop after this many frames (0: until SIGINT/SIGTERM).
        #[arg(long, default_value_t = 0)]
        frames: u64,
        /// Inject a fault, counted from the first frame: stall@T+S, drop@T:N, corrupt@T:N.
        /// Repeatable.
        #[arg(long)]
        fault: Vec<String>,
    },
    /// The whole loop as processes on a CAN interface: `gpmp-hil drives`, `gpmp-hil camera`,
    /// `candump -L` and the adapter `gpmp run`, until the adapter ends (or --timeout). Shows the
    /// adapter's progress; writes the config used, every log, the candump log, the world's
    /// report, the bus checked against CiA 402 (summary.json) and timing.md into --out. Exits 0
    /// when the task completed, the bus was clean and the true objects end singulated with no
    /// collision. Needs the interface up (hil/run-cell.sh brings
    /// one up in a VM where the kernel has no vcan).
    Cell {
        /// The robot's config to start from.
        #[arg(long, default_value = "adapter/robot.toml")]
        config: PathBuf,
        #[command(flatten)]
        scene: SceneArgs,
        /// Output folder.
        #[arg(long, default_value = "target/hil/cell")]
        out: PathBuf,
        /// CAN interface.
        #[arg(long, default_value = "vcan0")]
        can: String,
        /// Running under emulation (the VM): frames may be 15 s old, the camera renders at
        /// 2 Hz. Default: set when GPMP_IN_VM is.
        #[arg(long)]
        emulated: bool,
        /// Action cap.
        #[arg(long, default_value_t = 30)]
        max_actions: u32,
        /// A drive fault (as `gpmp-hil drives --fault`, counted from the arm's first move).
        #[arg(long)]
        drive_fault: Vec<String>,
        /// A camera fault (as `gpmp-hil camera --fault`).
        #[arg(long)]
        camera_fault: Vec<String>,
        /// SIGKILL the adapter this many seconds into its first motion, then start it again
        /// (it resumes from its checkpoint).
        #[arg(long)]
        kill_after: Option<f32>,
        /// Give up after this many seconds.
        #[arg(long, default_value_t = 900.0)]
        timeout: f32,
    },
    /// The full-factorial study of 4.2: 2 sizes × 3 object counts × 5 scenes × reps × 2 methods;
    /// with `--task groceries`, 3.8's task on 20 scenes of 6–9 groceries, GPMP (with α and β,
    /// and with both 0) against random.
    Experiment {
        /// Which task.
        #[arg(long = "task", value_enum, default_value = "singulation")]
        which: TaskKind,
        /// Repetitions of each (scene, method) (singulation).
        #[arg(long, default_value_t = 5)]
        reps: usize,
        /// Seed of the scenes and runs.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Output folder (results.csv, summary.md, PNG plots).
        #[arg(long)]
        out: PathBuf,
        /// Worker threads (default: all cores).
        #[arg(long)]
        jobs: Option<usize>,
        #[command(flatten)]
        task: TaskArgs,
    },
    /// Solve one groceries scene (3.8) with GPMP, printing every action and writing a picture
    /// like Fig. 3.7 per step (counter and cabinet).
    Groceries {
        /// Which scene (its index in the study: 6 + index mod 4 groceries).
        #[arg(long, default_value_t = 0)]
        scene: usize,
        /// Seed of the scenes (as in the experiment).
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Seed of the run's placement errors and tie-breaks (default: the experiment's GPMP
        /// run of this scene, so the run replays it).
        #[arg(long)]
        run_seed: Option<u64>,
        /// Output folder for the step pictures.
        #[arg(long)]
        out: Option<PathBuf>,
        #[command(flatten)]
        task: TaskArgs,
    },
    /// Solve one scene, printing every action and writing a picture per step.
    Singulate {
        #[command(flatten)]
        scene: SceneArgs,
        /// Seed of the run's placement errors and random choices (default: --seed).
        #[arg(long, conflicts_with = "rep")]
        run_seed: Option<u64>,
        /// Replay repetition REP of this study scene and method as `experiment` (same --seed)
        /// ran it: the experiment's run seed.
        #[arg(long)]
        rep: Option<usize>,
        /// Output folder for the step pictures.
        #[arg(long)]
        out: Option<PathBuf>,
        #[arg(long, value_enum, default_value = "gpmp")]
        method: Method,
        #[command(flatten)]
        task: TaskArgs,
    },
    /// Segment rendered noisy frames of the study's scenes and score the primitives against the
    /// truth, for gpmp's segmentation, the thesis's plain Algorithm 2 and each improvement.
    PerceptionReport {
        /// Noise draws per scene.
        #[arg(long, default_value_t = 10)]
        draws: usize,
        /// Seed of the scenes (as in the experiment) and of the noise.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Use only the first N of the 30 scenes.
        #[arg(long)]
        scenes: Option<usize>,
        /// Worker threads (default: all cores).
        #[arg(long)]
        jobs: Option<usize>,
        /// Also write the report here as Markdown.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Plan pick-and-places for GPMP's best actions on the large N = 6 scenes with the default
    /// budget and a long one: planning time and completeness.
    MotionReport {
        /// Seed of the scenes.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Scenes (indices 0..N).
        #[arg(long, default_value_t = 30)]
        scenes: usize,
        /// Best-ranked actions planned per scene.
        #[arg(long, default_value_t = 5)]
        actions: usize,
        /// The long budget, as a multiple of the default.
        #[arg(long, default_value_t = 100)]
        factor: u32,
        /// What the long budget multiplies.
        #[arg(long, value_enum, default_value = "both")]
        scale: gpmp_hil::motion_report::Scale,
        /// Worker threads (default: all cores).
        #[arg(long)]
        jobs: Option<usize>,
        /// Also write report.md and problems.csv here.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Render one depth frame of a scene (the simulated camera) into a folder: depth.png,
    /// camera_info.yaml, camera_pose.txt and the true primitives as truth.json.
    Render {
        /// (`--seed` also seeds the noise.)
        #[command(flatten)]
        scene: SceneArgs,
        /// The ideal depth, without the sensor's errors.
        #[arg(long)]
        no_noise: bool,
        /// Render the scene with one object moved on the table: `INDEX,DX,DY` (m). Refused if it
        /// would leave the task space or touch another object.
        #[arg(long, value_name = "INDEX,DX,DY")]
        moved: Option<String>,
        /// Seed of the noise (default: --seed).
        #[arg(long)]
        noise_seed: Option<u64>,
        #[arg(long)]
        out: PathBuf,
    },
    /// Pictures of the arm's planning: the grasp candidates of each primitive (Fig. 3.5) and the
    /// pick-and-place of GPMP's first action on a scene, drawn over the belief.
    ArmPictures {
        #[command(flatten)]
        scene: SceneArgs,
        #[arg(long)]
        out: PathBuf,
    },
    /// Write one of the study's scenes as a TOML scene file (a template for your own).
    Scene {
        #[command(flatten)]
        study: StudySceneArgs,
        /// Where to write it (stdout if absent).
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

/// Moves one object of a scene by `INDEX,DX,DY` (m), checked: it stays in the task space and
/// touches no other object.
fn move_object(sc: &mut Scene, spec: &str) -> Result<()> {
    let parts: Vec<&str> = spec.split(',').map(str::trim).collect();
    let [i, dx, dy] = parts[..] else {
        bail!("--moved: expected INDEX,DX,DY (got {spec:?})");
    };
    let i: usize = i
        .parse()
        .with_context(|| format!("--moved: index {i:?} is not a number"))?;
    let d: Vec<f32> = [dx, dy]
        .iter()
        .map(|t| {
            t.parse::<f32>()
                .ok()
                .filter(|x| x.is_finite())
                .with_context(|| format!("--moved: {t:?} is not a finite distance"))
        })
        .collect::<Result<_>>()?;
    if i >= sc.objects.len() {
        bail!(
            "--moved: the scene has {} objects, no index {i}",
            sc.objects.len()
        );
    }
    sc.objects[i].primitive.pose.translation.vector += gpmp_core::math::Vec3::new(d[0], d[1], 0.0);
    let p = sc.objects[i].primitive;
    let (b, g) = (p.aabb(), sc.grid.aabb());
    if b.min.x < g.min.x || b.min.y < g.min.y || b.max.x > g.max.x || b.max.y > g.max.y {
        bail!("--moved: object {i} would leave the task space");
    }
    for (j, o) in sc.objects.iter().enumerate() {
        if j != i && gpmp_core::distance::gjk_distance(&o.primitive, &p) <= 0.0 {
            bail!("--moved: object {i} would touch object {j}");
        }
    }
    Ok(())
}

/// `--jobs`, or every core.
fn jobs_or_cores(jobs: Option<usize>) -> usize {
    jobs.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    })
    .max(1)
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.cmd {
        Cmd::Drives {
            config,
            scene,
            can,
            world_service,
            report,
            fault,
        } => gpmp_hil::drives_process::run(&gpmp_hil::drives_process::DrivesOptions {
            config,
            scene: scene.load()?,
            can,
            world_service,
            report,
            faults: fault
                .iter()
                .map(|f| gpmp_hil::drives_process::DriveFault::parse(f))
                .collect::<Result<_>>()?,
        }),
        Cmd::Camera {
            config,
            scene,
            world_service,
            rate,
            replay,
            noise_seed,
            frames,
            fault,
        } => gpmp_hil::camera_process::run(&gpmp_hil::camera_process::CameraOptions {
            config,
            scene: scene.load()?,
            world_service,
            rate,
            replay,
            seed: noise_seed,
            frames,
            faults: fault
                .iter()
                .map(|f| gpmp_hil::camera_process::CameraFault::parse(f))
                .collect::<Result<_>>()?,
        }),
        Cmd::Cell {
            config,
            scene,
            out,
            can,
            emulated,
            max_actions,
            drive_fault,
            camera_fault,
            kill_after,
            timeout,
        } => {
            if !(timeout.is_finite() && timeout > 0.0) {
                bail!("--timeout: must be a positive number of seconds");
            }
            if kill_after.is_some_and(|k| !(k.is_finite() && k >= 0.0)) {
                bail!("--kill-after: must be a number of seconds, at least 0");
            }
            scene.load()?;
            for f in &drive_fault {
                gpmp_hil::drives_process::DriveFault::parse(f)?;
            }
            for f in &camera_fault {
                gpmp_hil::camera_process::CameraFault::parse(f)?;
            }
            let s = gpmp_hil::cell_run::run(&gpmp_hil::cell_run::CellOptions {
                config,
                scene_args: scene.to_args(),
                out: out.clone(),
                can,
                emulated: emulated || std::env::var_os("GPMP_IN_VM").is_some(),
                max_actions,
                drive_faults: drive_fault,
                camera_faults: camera_fault,
                kill_after,
                timeout,
            })?;
            print!("{}", gpmp_hil::cell_run::timing_report(&s));
            println!(
                "cell: {} after {:.0} s; {} adapter run(s); bus: {} violations",
                if s.complete {
                    "task complete"
                } else {
                    "task NOT complete"
                },
                s.seconds,
                s.runs.len(),
                s.violations.len()
            );
            for v in &s.violations {
                println!("  {v}");
            }
            let world_ok = match &s.world {
                Some(w) => {
                    println!(
                        "cell: world: {} grasps, {} colliding steps, objects {} (least gap {:.3} m)",
                        w.grasps,
                        w.collisions,
                        if w.singulated { "singulated" } else { "NOT singulated" },
                        w.min_gap_m
                    );
                    w.singulated && w.collisions == 0
                }
                None => false,
            };
            if !(s.complete && s.violations.is_empty() && world_ok) {
                bail!("see {}", out.join("summary.json").display());
            }
            Ok(())
        }
        Cmd::Experiment {
            which: TaskKind::Groceries,
            seed,
            out,
            jobs,
            task,
            ..
        } => {
            let (cfg, alpha, beta) = task.groceries()?;
            let t0 = Instant::now();
            let done = std::sync::atomic::AtomicUsize::new(0);
            let total =
                gpmp_hil::groceries::STUDY_SCENES * gpmp_hil::groceries::agents(alpha, beta).len();
            let rows = gpmp_hil::groceries::run_study(
                gpmp_hil::groceries::STUDY_SCENES,
                seed,
                alpha,
                beta,
                &cfg,
                jobs_or_cores(jobs),
                |r| {
                    let n = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                    eprintln!(
                        "[{n}/{total}] scene {:2} {:<11} {:3} actions, {}",
                        r.scene,
                        r.agent,
                        r.ending.outcome.actions,
                        if r.ending.outcome.solved {
                            "solved"
                        } else {
                            "NOT solved"
                        }
                    );
                },
            )?;
            let wall = t0.elapsed().as_secs_f64();
            let md = gpmp_hil::groceries::write_study(&rows, alpha, beta, &cfg, &out, wall)?;
            println!("{md}");
            println!("results in {}", out.display());
            Ok(())
        }
        Cmd::Groceries {
            scene,
            seed,
            run_seed,
            out,
            task,
        } => {
            let (cfg, alpha, beta) = task.groceries()?;
            let run = run_seed.unwrap_or_else(|| gpmp_hil::groceries::run_seed(seed, scene, 0));
            let e = gpmp_hil::groceries::solve_one(
                scene,
                seed,
                run,
                alpha,
                beta,
                &cfg,
                out.as_deref(),
            )?;
            if !e.outcome.solved {
                bail!("the task was not completed");
            }
            Ok(())
        }
        Cmd::Experiment {
            reps,
            seed,
            out,
            jobs,
            task,
            ..
        } => {
            if reps == 0 {
                bail!("--reps: must be at least 1");
            }
            let jobs = jobs_or_cores(jobs);
            let cfg = StudyConfig {
                reps,
                seed,
                jobs,
                episode: task.episode()?,
                progress: true,
            };
            let t0 = Instant::now();
            let runs = run_study(&cfg)?;
            let wall = t0.elapsed().as_secs_f64();
            let summary = write_outputs(&runs, &cfg, &out, wall)?;
            let findings = summary
                .split("## The thesis's findings on these runs")
                .nth(1)
                .unwrap_or("");
            println!(
                "{} runs in {wall:.1} s; results in {}",
                runs.len(),
                out.display()
            );
            println!(
                "{}",
                findings.split("## Figures").next().unwrap_or("").trim()
            );
            Ok(())
        }
        Cmd::Singulate {
            scene,
            run_seed,
            rep,
            out,
            method,
            task,
        } => {
            let sc = scene.load()?;
            check_coverage(&sc)?;
            let st = scene.study;
            let seed = match rep {
                Some(r) => gpmp_hil::experiment::run_seed(
                    st.seed,
                    st.size.into(),
                    st.objects,
                    st.index,
                    r,
                    method,
                ),
                None => run_seed.unwrap_or(st.seed),
            };
            singulate(&sc, method, seed, out, &task.episode()?)
        }
        Cmd::MotionReport {
            seed,
            scenes,
            actions,
            factor,
            scale,
            jobs,
            out,
        } => {
            if scenes == 0 || actions == 0 || factor == 0 {
                bail!("--scenes, --actions and --factor must be at least 1");
            }
            let cfg = gpmp_hil::motion_report::ReportConfig {
                seed,
                scenes,
                actions,
                factor,
                jobs: jobs_or_cores(jobs),
                scale,
            };
            let bar = indicatif::ProgressBar::new(scenes as u64);
            let t0 = Instant::now();
            let rows = gpmp_hil::motion_report::run(&cfg, &bar)?;
            bar.finish_and_clear();
            let text = format!(
                "{}
{:.1} s on {} thread(s).\n",
                gpmp_hil::motion_report::summary(&rows, &cfg),
                t0.elapsed().as_secs_f64(),
                cfg.jobs
            );
            print!("{text}");
            if let Some(dir) = out {
                std::fs::create_dir_all(&dir)
                    .with_context(|| format!("creating {}", dir.display()))?;
                std::fs::write(dir.join("report.md"), &text)?;
                std::fs::write(
                    dir.join("problems.csv"),
                    gpmp_hil::motion_report::csv(&rows),
                )?;
            }
            Ok(())
        }
        Cmd::PerceptionReport {
            draws,
            seed,
            scenes,
            jobs,
            out,
        } => {
            if draws == 0 {
                bail!("--draws: must be at least 1");
            }
            let all = gpmp_hil::experiment::study_scenes(seed)?;
            let list: Vec<(usize, Scene)> = all
                .into_values()
                .enumerate()
                .take(scenes.unwrap_or(usize::MAX))
                .collect();
            let jobs = jobs_or_cores(jobs);
            let configs = gpmp_hil::perception::report_configs();
            let bar = indicatif::ProgressBar::new((list.len() * draws) as u64);
            let t0 = Instant::now();
            let figs = gpmp_hil::perception::run_report(&configs, &list, draws, seed, jobs, &bar);
            bar.finish_and_clear();
            let mut text = format!(
                "# Perception report\n\n{} scenes × {draws} noise draws, seed {seed}, {:.1} s on {jobs} thread(s). Visible objects: at least {} pixels in view.\n\n| configuration | observations | type right | median centre error | median dimension error | type flips | median ms/frame |\n|---|---:|---:|---:|---:|---:|---:|\n",
                list.len(),
                t0.elapsed().as_secs_f64(),
                gpmp_hil::perception::MIN_VISIBLE
            );
            for ((name, _), f) in configs.iter().zip(&figs) {
                text += &format!(
                    "| {name} | {} | {:.1} % | {:.1} mm | {:.1} mm | {:.1} % | {:.1} |\n",
                    f.observations,
                    100.0 * f.type_right,
                    1000.0 * f.median_centre,
                    1000.0 * f.median_dim,
                    100.0 * f.flip_rate,
                    f.median_ms
                );
            }
            print!("{text}");
            if let Some(p) = out {
                std::fs::write(&p, &text).with_context(|| format!("writing {}", p.display()))?;
            }
            Ok(())
        }
        Cmd::Render {
            scene,
            no_noise,
            moved,
            noise_seed,
            out,
        } => {
            let mut sc = scene.load()?;
            if let Some(m) = &moved {
                move_object(&mut sc, m)?;
            }
            let seed = noise_seed.unwrap_or(scene.study.seed);
            std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
            let cam = gpmp_hil::render::full_camera(&sc);
            let truth = sc.object_set();
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let model = gpmp_core::sensor::SensorModel::default();
            let noise: Option<&mut dyn rand::RngCore> =
                if no_noise { None } else { Some(&mut rng) };
            let frame = gpmp_hil::render::render(&sc, &truth, &cam, noise, &model);
            let k = cam.intrinsics;
            gpmp_adapter::depth_png::write(
                &out.join("depth.png"),
                k.width as u32,
                k.height as u32,
                &frame.depth,
            )?;
            std::fs::write(
                out.join("camera_info.yaml"),
                gpmp_adapter::camera_info::to_yaml(&k, "gpmp_sim"),
            )?;
            std::fs::write(
                out.join("camera_pose.txt"),
                gpmp_adapter::pose_arg::format(&cam.pose) + "\n",
            )?;
            let prims: Vec<_> = sc
                .objects
                .iter()
                .enumerate()
                .map(|(i, o)| {
                    (
                        o.primitive,
                        frame.truth.iter().filter(|&&t| t as usize == i).count() as u32,
                    )
                })
                .collect();
            std::fs::write(
                out.join("truth.json"),
                gpmp_adapter::primitives_json::to_json(&prims),
            )?;
            println!(
                "wrote {} (camera pose {})",
                out.display(),
                gpmp_adapter::pose_arg::format(&cam.pose)
            );
            Ok(())
        }
        Cmd::ArmPictures { scene, out } => {
            let sc = scene.load()?;
            std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(scene.study.seed);
            let arm = gpmp_core::study::arm_for(&sc.grid, &mut rng)
                .ok_or_else(|| anyhow::anyhow!("the arm cannot reach its home over this scene"))?;
            gpmp_hil::arm_picture::save(
                &gpmp_hil::arm_picture::grasp_candidates_image(&arm.grasp),
                &out.join("grasp_candidates.png"),
            )?;
            let world = gpmp_hil::sim::World::new(&sc)?;
            let mut scratch: Box<gpmp_core::planner::Scratch<CELLS, RAYS>> =
                Box::new(gpmp_core::planner::Scratch::new());
            let mut scored = gpmp_hil::sim::scored_actions(
                &world.belief,
                &world.known,
                &sc.camera,
                &gpmp_core::singulation::Singulation::default(),
                &gpmp_core::planner::PlannerConfig::default(),
                &mut scratch,
            )?;
            gpmp_hil::sim::best_first(&mut scored);
            let ranked: Vec<_> = scored.iter().map(|s| s.action).collect();
            let mut rig = gpmp_hil::motion::ArmRig::new(arm);
            let (found, ex) = rig.plan_first(&world.belief, &world.known, &ranked, &mut rng);
            let Some((action, plan)) = found else {
                bail!("no action of this scene can be carried out by the arm");
            };
            gpmp_hil::arm_picture::save(
                &gpmp_hil::arm_picture::pick_place_image(&world.belief, &rig.arm, &plan),
                &out.join("pick_place.png"),
            )?;
            println!(
                "object {} moved by ({:.3}, {:.3}) m: {} waypoints, planned in {:.1} ms ({} action(s) tried); pictures in {}",
                action.object,
                action.translation.x,
                action.translation.y,
                plan.waypoints.len(),
                ex.plan_ms,
                ex.tried,
                out.display()
            );
            Ok(())
        }
        Cmd::Scene { study, out } => {
            let sc = study.scene()?;
            let StudySceneArgs {
                size,
                objects,
                seed,
                index,
            } = study;
            let text = format!("# gpmp scene file: study scene {index} of the {} task space with {objects} objects (seed {seed})\n{}", Size::from(size).name(), sc.to_toml()?);
            match out {
                Some(p) => {
                    std::fs::write(&p, text).with_context(|| format!("writing {}", p.display()))?
                }
                None => print!("{text}"),
            }
            Ok(())
        }
    }
}

fn singulate(
    scene: &Scene,
    method: Method,
    seed: u64,
    out: Option<PathBuf>,
    cfg: &EpisodeConfig,
) -> Result<()> {
    if let Some(d) = &out {
        std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
        write_belief_png(&World::new(scene)?.belief, &d.join("step_000.png"))?;
    }
    println!(
        "{} objects; occluded voxels at the start: {}",
        scene.objects.len(),
        World::new(scene)?.belief.occluded_count()
    );
    let mut scratch: Box<Scratch<CELLS, RAYS>> = Box::new(Scratch::new());
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut n = 0;
    let mut err = None;
    let mut safety_before = gpmp_hil::perceived::Safety::default();
    let outcome = run_episode(scene, method, cfg, &mut rng, &mut scratch, |world, st| {
        n += 1;
        let v = |p: &gpmp_core::math::Vec3| format!("({:.3}, {:.3}, {:.3})", p.x, p.y, p.z);
        println!(
            "{n:3}: {} [{}] from {} to {} (planned {}) reward {:.3} R_v {} d_eff {:.3} select {:.2} ms; occluded now {}",
            st.name,
            st.object,
            v(&st.from),
            v(&st.to),
            v(&st.planned),
            st.reward,
            st.revealed,
            st.progress,
            st.select_ms,
            st.occluded_after
        );
        if let Some(m) = &st.motion {
            println!(
                "     arm: planned in {:.1} ms ({} action(s) tried), path {:.2} rad, {:.2} s at 4 ms, {} colliding samples",
                m.plan_ms, m.tried, m.path_rad, m.duration_s, m.collisions
            );
            if let Some(c) = &m.first_contact {
                println!("     first contact: {c}");
            }
            if m.tried > 1 {
                println!(
                    "     refused: {} not graspable (failed at pre-grasp/grasp/approach/lift/path from home: {:?}; objects {:?}), {} no placement",
                    m.not_graspable.iter().sum::<usize>(),
                    m.not_graspable,
                    m.ungraspable
                        .iter()
                        .map(|&k| world.known.get(k).pose.translation.vector)
                        .map(|v| format!("({:.2}, {:.2}, {:.2})", v.x, v.y, v.z))
                        .collect::<Vec<_>>(),
                    m.no_placement
                );
            }
        }
        if let Some(p) = world.perception.as_ref() {
            let (now, was) = (p.safety, safety_before);
            if now != was {
                println!(
                    "     UNSAFE: {} pick(s) of nothing, {} place(s) on a true object, {} place(s) over occluded cells",
                    now.phantom_picks - was.phantom_picks,
                    now.placed_on_objects - was.placed_on_objects,
                    now.placed_in_occluded - was.placed_in_occluded
                );
            }
            safety_before = now;
        }
        if let Some(r) = world.perception.as_ref().and_then(|p| p.last.as_ref()) {
            let ids = |t: &gpmp_core::update::Tracks| {
                t.iter()
                    .map(|t| t.to_string())
                    .collect::<Vec<_>>()
                    .join(",")
            };
            println!(
                "     update: {} moved pixels, {} unexplained, {} fits ({} second fits), relocated [{}], still there [{}], hidden [{}], gone [{}], added [{}]; {} objects known",
                r.moved_pixels,
                r.unexplained_pixels,
                r.fits,
                r.sides_of_still_objects,
                ids(&r.relocated),
                ids(&r.still_there),
                ids(&r.hidden),
                ids(&r.vanished),
                ids(&r.added),
                world.known.len()
            );
        }
        if let Some(d) = &out {
            if let Err(e) = write_belief_png(&world.belief, &d.join(format!("step_{n:03}.png"))) {
                err.get_or_insert(e);
            }
        }
    })?;
    if let Some(e) = err {
        return Err(e);
    }
    if cfg.kinematics {
        println!(
            "arm: {} trajectory samples met a true object",
            outcome.collisions
        );
    }
    if let Some(s) = &outcome.safety {
        println!(
            "perception: {} picks of nothing, {} places on a true object, {} places over occluded cells",
            s.phantom_picks, s.placed_on_objects, s.placed_in_occluded
        );
    }
    if outcome.solved {
        println!("solved in {} actions", outcome.actions);
    } else {
        println!(
            "not solved after {} actions: {}",
            outcome.actions,
            outcome.stopped.unwrap_or_default()
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn task_args(args: &[&str]) -> TaskArgs {
        let mut v = vec!["gpmp-hil", "groceries"];
        v.extend_from_slice(args);
        match Cli::try_parse_from(v).expect("arguments parse").cmd {
            Cmd::Groceries { task, .. } => task,
            _ => unreachable!(),
        }
    }

    /// Each task's weights have their own defaults under the same flags, and a weight of the
    /// other task, a bad weight or an unsupported mode is refused with the reason.
    #[test]
    fn task_weights_default_per_task_and_bad_ones_are_refused() {
        let (_, alpha, beta) = task_args(&[]).groceries().unwrap();
        assert_eq!((alpha, beta), (0.01, 0.002));
        assert_eq!(task_args(&[]).episode().unwrap().task.beta, 1.0);
        let (_, alpha, beta) = task_args(&["--alpha", "0", "--beta", "0"])
            .groceries()
            .unwrap();
        assert_eq!((alpha, beta), (0.0, 0.0));
        let e = task_args(&["--alpha=-1"])
            .groceries()
            .unwrap_err()
            .to_string();
        assert!(e.contains("--alpha"), "{e}");
        let e = task_args(&["--beta", "NaN"])
            .groceries()
            .unwrap_err()
            .to_string();
        assert!(e.contains("--beta"), "{e}");
        let e = task_args(&["--alpha", "0.1"])
            .episode()
            .unwrap_err()
            .to_string();
        assert!(e.contains("groceries"), "{e}");
        let e = task_args(&["--kinematics", "on"])
            .groceries()
            .unwrap_err()
            .to_string();
        assert!(e.contains("idealised"), "{e}");
        let e = task_args(&["--max-actions", "0"])
            .groceries()
            .unwrap_err()
            .to_string();
        assert!(e.contains("--max-actions"), "{e}");
    }
}
