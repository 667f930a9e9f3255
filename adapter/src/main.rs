//! `gpmp`: the process that runs on the robot's onboard computer, and its offline tools.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{anyhow, Context, Result};
use clap::{Parser, Subcommand};
use gpmp_adapter::cmd::segment::{
    belief_json, frame_belief, load, overlay, parse_grid, write_or_print, Buffers,
};
use gpmp_core::belief::Belief;
use gpmp_core::geometry::object::ObjectSet;
use gpmp_core::motion::pickplace::PlanScratch;
use gpmp_core::perception::cloud::DepthFrame;
use gpmp_core::perception::segment::SegmentConfig;
use gpmp_core::plan::select::Scratch;
use rand::SeedableRng;

use gpmp_core::capacity::{CELLS, RAYS};

#[derive(Parser)]
#[command(
    name = "gpmp",
    version,
    about = "gpmp: geometric-primitive manipulation planning on the robot"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(clap::Args)]
struct FrameArgs {
    /// 16-bit PNG depth image, millimetres, 0 = no return.
    #[arg(long, required_unless_present = "cloud", conflicts_with = "cloud")]
    depth: Option<PathBuf>,
    /// An organized PCD point cloud (v0.7: ascii, binary or binary_compressed; fields x y z in
    /// the optical frame, NaN = no return) instead of a depth image.
    #[arg(long)]
    cloud: Option<PathBuf>,
    /// Intrinsics in the ROS camera_info YAML format; with --cloud, recovered from the
    /// organized points when absent.
    #[arg(long, required_unless_present = "cloud")]
    camera_info: Option<PathBuf>,
    /// The camera's optical frame in the world (z up): x,y,z,qx,qy,qz,qw; or `auto`: z up
    /// along the supporting plane's normal, the table top at z = 0, x the viewing direction
    /// laid onto it (the pose found is printed on stderr).
    #[arg(long, allow_hyphen_values = true)]
    camera_pose: String,
    /// Seed of RANSAC's sampling.
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

impl FrameArgs {
    /// The frame these arguments name, with its camera.
    fn load(&self) -> Result<(Vec<u16>, gpmp_core::belief::camera::Camera)> {
        use gpmp_adapter::cmd::segment::FrameSource;
        let src = match (&self.depth, &self.cloud, &self.camera_info) {
            (Some(depth), _, Some(camera_info)) => FrameSource::DepthPng { depth, camera_info },
            (_, Some(cloud), camera_info) => FrameSource::Cloud {
                cloud,
                camera_info: camera_info.as_deref(),
            },
            _ => anyhow::bail!("give --depth and --camera-info, or --cloud"),
        };
        let (depth, cam) = load(&src, &self.camera_pose, self.seed)?;
        if self.camera_pose.trim() == "auto" {
            eprintln!(
                "camera pose (from the supporting plane): {}",
                gpmp_adapter::formats::pose::format(&cam.pose)
            );
        }
        Ok((depth, cam))
    }
}

#[derive(Subcommand)]
enum Cmd {
    /// Run the configured task on the robot: frames from the camera driver over iceoryx2,
    /// joint targets to the drives over SocketCAN. SIGINT/SIGTERM halt the drives and
    /// checkpoint; the next run resumes.
    Run {
        /// The robot's configuration (TOML).
        #[arg(long)]
        config: PathBuf,
        /// Start afresh even if a checkpoint exists.
        #[arg(long)]
        fresh: bool,
        /// Logs as JSON lines instead of text.
        #[arg(long)]
        log_json: bool,
    },
    /// Ask the running `gpmp run` something over its control service: `status`, `resume` (the
    /// halted drives, refused while the fault's cause remains), `home` (resume, back home,
    /// end the run) or `stop` (halt, checkpoint, end). Exits 1 when refused.
    Ctl {
        /// status, resume, home or stop.
        #[arg(value_parser = ["status", "resume", "home", "stop"])]
        command: String,
        /// The robot's configuration (its `run.control_service`); without it the default
        /// service.
        #[arg(long)]
        config: Option<PathBuf>,
        /// How long to wait for the answer (s).
        #[arg(long, default_value_t = 30.0)]
        timeout: f64,
    },
    /// Check a configuration and name every bad field.
    CheckConfig {
        /// The robot's configuration (TOML).
        config: PathBuf,
    },
    /// Print the size of the planner's whole working state (fixed storage, no heap).
    Memory,
    /// Fit geometric primitives to one depth frame (Algorithm 2).
    Segment {
        #[command(flatten)]
        frame: FrameArgs,
        /// Write the primitives here as JSON (stdout if absent).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Write the segmentation overlay (Figs. 3.4/4.1) as PNG.
        #[arg(long)]
        overlay: Option<PathBuf>,
        /// Run plain Algorithm 2, without gpmp's improvements.
        #[arg(long)]
        plain: bool,
    },
    /// The belief of one depth frame on a voxel grid, as JSON.
    Belief {
        #[command(flatten)]
        frame: FrameArgs,
        /// The grid: x0,y0,z0,x1,y1,z1,voxel (m).
        #[arg(long, allow_hyphen_values = true)]
        grid: String,
        /// Output JSON.
        #[arg(long)]
        out: PathBuf,
        /// Also write the frame's world points, one `x y z` line each after a first line with
        /// the camera position (for other mapping tools, e.g. OctoMap).
        #[arg(long)]
        world_points: Option<PathBuf>,
    },
}

fn run_task(config: &std::path::Path, fresh: bool, log_json: bool) -> Result<()> {
    use std::sync::atomic::AtomicBool;
    use std::sync::Arc;
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    if log_json {
        tracing_subscriber::fmt()
            .json()
            .with_env_filter(filter)
            .init();
    } else {
        tracing_subscriber::fmt().with_env_filter(filter).init();
    }
    let setup = gpmp_adapter::formats::config::Setup::read(config)?;
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, stop.clone())?;
    }
    let port = gpmp_adapter::io::can_port::SocketCanPort::open(&setup.file.can.interface)?;
    let mut opts = gpmp_adapter::cmd::run::RunOptions::new(stop);
    opts.resume = !fresh;
    let ended = gpmp_adapter::cmd::run::run(&setup, Box::new(port), &opts)?;
    println!("{ended:?}");
    Ok(())
}

fn ctl(command: &str, config: Option<&std::path::Path>, timeout: f64) -> Result<()> {
    use gpmp_adapter::io::control_ipc::{request, Command, Outcome, SERVICE_NAME};
    let service = match config {
        Some(c) => gpmp_adapter::formats::config::Setup::read(c)?
            .file
            .run
            .control_service
            .clone(),
        None => SERVICE_NAME.to_string(),
    };
    let c = Command::parse(command).ok_or_else(|| anyhow!("no command '{command}'"))?;
    // Only iceoryx2's errors: its notes (no config file, defaults used) are no answer.
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    if !(timeout.is_finite() && timeout > 0.0) {
        return Err(anyhow!("--timeout must be > 0 s"));
    }
    let reply = request(
        &service,
        c,
        std::time::Duration::from_secs_f64(timeout.min(3600.0)),
    )
    .map_err(|e| anyhow!("{e}"))?;
    match reply.outcome {
        Outcome::Done => {
            println!("{}", reply.text);
            Ok(())
        }
        Outcome::Refused => Err(anyhow!("refused: {}", reply.text)),
        Outcome::Unknown => Err(anyhow!("the run does not know it: {}", reply.text)),
    }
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

/// Nodes per RRT tree in the motion planner's scratch.
const MOTION_TREE: usize = 4096;

fn run(cli: Cli) -> Result<()> {
    match cli.cmd {
        Cmd::Run {
            config,
            fresh,
            log_json,
        } => run_task(&config, fresh, log_json),
        Cmd::Ctl {
            command,
            config,
            timeout,
        } => ctl(&command, config.as_deref(), timeout),
        Cmd::CheckConfig { config } => match gpmp_adapter::formats::config::Setup::load(&config) {
            Ok(s) => {
                println!(
                    "{}: ok — {} drives on {} ({} µs cycle), {} voxels, camera {} × {}",
                    config.display(),
                    s.drives.len(),
                    s.file.can.interface,
                    s.master.cycle_us,
                    s.grid.cells(),
                    s.camera.intrinsics.width,
                    s.camera.intrinsics.height
                );
                Ok(())
            }
            Err(problems) => {
                for p in &problems {
                    eprintln!("{}: {p}", config.display());
                }
                Err(anyhow!(
                    "{} problem(s) in {}",
                    problems.len(),
                    config.display()
                ))
            }
        },
        Cmd::Memory => {
            let belief = core::mem::size_of::<Belief<CELLS>>();
            let scratch = core::mem::size_of::<Scratch<CELLS, RAYS>>();
            let objects = core::mem::size_of::<ObjectSet>();
            println!(
                "capacity: {CELLS} cells, {RAYS} rays, {} objects",
                gpmp_core::geometry::object::MAX_OBJECTS
            );
            println!("belief x̃        {belief:>8} B");
            println!("planner scratch {scratch:>8} B");
            println!("known objects   {objects:>8} B");
            let total = belief + scratch + objects;
            println!(
                "total           {total:>8} B ({:.1} KiB)",
                total as f64 / 1024.0
            );
            // Motion planning's own working memory, kept apart from the selection's.
            let motion = core::mem::size_of::<PlanScratch<CELLS, MOTION_TREE>>();
            println!(
                "motion scratch  {motion:>8} B ({:.1} KiB: two trees of {MOTION_TREE} nodes, a height map, three distance fields)",
                motion as f64 / 1024.0
            );
            Ok(())
        }
        Cmd::Segment {
            frame,
            out,
            overlay: ov,
            plain,
        } => {
            let (depth, cam) = frame.load()?;
            let df = DepthFrame {
                depth: &depth,
                camera: cam,
                scale: 0.001,
                free_to: &[],
            };
            let mut bufs = Buffers::new(
                cam.intrinsics.width as usize,
                cam.intrinsics.height as usize,
            );
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(frame.seed);
            let cfg = if plain {
                SegmentConfig::plain()
            } else {
                SegmentConfig::default()
            };
            let (fits, rep) = bufs.segment(&df, &cfg, &mut rng)?;
            if rep.table.is_none() {
                eprintln!("no table in view: no primitives");
            }
            let prims: Vec<_> = fits.iter().map(|f| (f.primitive, f.inliers)).collect();
            write_or_print(
                out.as_deref(),
                &gpmp_adapter::formats::primitives_json::to_json(&prims),
            )?;
            if let Some(p) = ov {
                let k = cam.intrinsics;
                overlay(
                    k.width as u32,
                    k.height as u32,
                    &depth,
                    &bufs.segment_of,
                    &fits,
                )
                .save(&p)
                .with_context(|| format!("writing {}", p.display()))?;
            }
            Ok(())
        }
        Cmd::Belief {
            frame,
            grid,
            out,
            world_points,
        } => {
            let g = parse_grid(&grid)?;
            let (depth, cam) = frame.load()?;
            let (b, _) = frame_belief(&depth, &cam, g, frame.seed)?;
            if let Some(path) = world_points {
                let mut pts = vec![gpmp_core::perception::cloud::NO_POINT; cam.pixels()];
                gpmp_core::perception::cloud::backproject(
                    &DepthFrame {
                        depth: &depth,
                        camera: cam,
                        scale: 0.001,
                        free_to: &[],
                    },
                    &mut pts,
                )?;
                let e = cam.position();
                let mut text = format!("{} {} {}\n", e.x, e.y, e.z);
                for p in pts.iter().filter(|p| p.x.is_finite()) {
                    text += &format!("{} {} {}\n", p.x, p.y, p.z);
                }
                write_or_print(Some(&path), &text)?;
            }
            write_or_print(Some(&out), &belief_json(&b))
        }
    }
}

#[cfg(test)]
mod tests {
    /// The command line's definition is consistent (no two arguments share a name, every
    /// `requires`/`conflicts_with` names an argument): clap checks it only when asked.
    #[test]
    fn the_command_line_is_well_formed() {
        use clap::CommandFactory;
        super::Cli::command().debug_assert();
    }
}
