//! `gpmp-hil drives`: the arm's joints and gripper as simulated CiA 402 drives on a CAN interface, and the
//! world that answers them (published for `gpmp-hil camera`). Stops on SIGINT/SIGTERM.

use crate::cmd::args::*;
use anyhow::Result;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// The adapter's robot.toml (axes, node ids, the arm).
    #[arg(long)]
    config: PathBuf,
    #[command(flatten)]
    scene: SceneArgs,
    /// CAN interface.
    #[arg(long, default_value = "vcan0")]
    can: String,
    /// iceoryx2 service of the world state.
    #[arg(long, default_value = gpmp_hil::rig::world_link::WORLD_SERVICE)]
    world_service: String,
    /// Write the final world (objects, grasps, collisions) here as JSON on exit.
    #[arg(long)]
    report: Option<PathBuf>,
    /// Inject a fault, counted from the arm's first move: silent:D@T+S, power:D@T+S (without
    /// power for S, then boots again), stuck:D@T+S (the joint blocked for S: a following
    /// error), emcy:D@T[:CODE], garbage@T[:N] (D: axis index, T and S in seconds). Repeatable.
    #[arg(long)]
    fault: Vec<String>,
}

impl Args {
    pub fn run(self) -> Result<()> {
        let Args {
            config,
            scene,
            can,
            world_service,
            report,
            fault,
        } = self;
        gpmp_hil::rig::drives_process::run(&gpmp_hil::rig::drives_process::DrivesOptions {
            config,
            scene: scene.load()?,
            can,
            world_service,
            report,
            faults: fault
                .iter()
                .map(|f| gpmp_hil::rig::drives_process::DriveFault::parse(f))
                .collect::<Result<_>>()?,
        })
    }
}
