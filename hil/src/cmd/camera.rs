//! `gpmp-hil camera`: a camera driver: renders the world of `gpmp-hil drives` (or replays recorded PNGs) and
//! publishes depth frames over iceoryx2 in the adapter's frame type.

use crate::cmd::args::*;
use anyhow::Result;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// The adapter's robot.toml (camera and its service).
    #[arg(long)]
    config: PathBuf,
    #[command(flatten)]
    scene: SceneArgs,
    /// iceoryx2 service of the world state.
    #[arg(long, default_value = gpmp_hil::rig::world_link::WORLD_SERVICE)]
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
}

impl Args {
    pub fn run(self) -> Result<()> {
        let Args {
            config,
            scene,
            world_service,
            rate,
            replay,
            noise_seed,
            frames,
            fault,
        } = self;
        gpmp_hil::rig::camera_process::run(&gpmp_hil::rig::camera_process::CameraOptions {
            config,
            scene: scene.load()?,
            world_service,
            rate,
            replay,
            seed: noise_seed,
            frames,
            faults: fault
                .iter()
                .map(|f| gpmp_hil::rig::camera_process::CameraFault::parse(f))
                .collect::<Result<_>>()?,
        })
    }
}
