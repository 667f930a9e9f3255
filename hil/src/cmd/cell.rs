//! `gpmp-hil cell`: the whole loop as processes on a CAN interface: `gpmp-hil drives`, `gpmp-hil camera`,
//! `candump -L` and the adapter `gpmp run`, until the adapter ends (or --timeout). Shows the
//! adapter's progress; writes the config used, every log, the candump log, the world's
//! report, the bus checked against CiA 402 (summary.json) and timing.md into --out. Exits 0
//! when the task completed, the bus was clean and the true objects end singulated with no
//! collision. Needs the interface up (hil/run-cell.sh brings
//! one up in a VM where the kernel has no vcan).

use crate::cmd::args::*;
use anyhow::{bail, Result};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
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
    /// Start the drives this many seconds after the adapter's CAN cycle started (drives
    /// powered after the computer) instead of before the adapter.
    #[arg(long)]
    drives_after: Option<f32>,
    /// Cut the adapter's link to the bus AT seconds into its first motion for SECS seconds
    /// (`AT+SECS`): the adapter gets its own vcan interface, joined to --can by the kernel's
    /// CAN gateway (cangw), as if its cable came off.
    #[arg(long)]
    cut_link: Option<String>,
    /// Give up after this many seconds.
    #[arg(long, default_value_t = 900.0)]
    timeout: f32,
    /// The operator answers each halt the adapter leaves to it with `gpmp ctl resume` this
    /// many seconds after it is reported, and again as long after each refusal.
    #[arg(long, default_value_t = 1.0)]
    operator_resume_after: f32,
    /// No operator: a halt left to the operator stays.
    #[arg(long)]
    no_operator: bool,
}

impl Args {
    pub fn run(self) -> Result<()> {
        let Args {
            config,
            scene,
            out,
            can,
            emulated,
            max_actions,
            drive_fault,
            camera_fault,
            kill_after,
            drives_after,
            cut_link,
            timeout,
            operator_resume_after,
            no_operator,
        } = self;
        {
            if !(timeout.is_finite() && timeout > 0.0) {
                bail!("--timeout: must be a positive number of seconds");
            }
            if kill_after.is_some_and(|k| !(k.is_finite() && k >= 0.0)) {
                bail!("--kill-after: must be a number of seconds, at least 0");
            }
            if drives_after.is_some_and(|k| !(k.is_finite() && k >= 0.0)) {
                bail!("--drives-after: must be a number of seconds, at least 0");
            }
            if !(operator_resume_after.is_finite() && operator_resume_after >= 0.0) {
                bail!("--operator-resume-after: must be a number of seconds, at least 0");
            }
            let cut_link = cut_link
                .as_deref()
                .map(gpmp_hil::rig::can_gateway::LinkCut::parse)
                .transpose()?;
            scene.load()?;
            for f in &drive_fault {
                gpmp_hil::rig::drives_process::DriveFault::parse(f)?;
            }
            for f in &camera_fault {
                gpmp_hil::rig::camera_process::CameraFault::parse(f)?;
            }
            let s = gpmp_hil::rig::process_cell::run(&gpmp_hil::rig::process_cell::CellOptions {
                config,
                scene_args: scene.to_args(),
                out: out.clone(),
                can,
                emulated: emulated || std::env::var_os("GPMP_IN_VM").is_some(),
                max_actions,
                drive_faults: drive_fault,
                camera_faults: camera_fault,
                kill_after,
                drives_after,
                cut_link,
                timeout,
                operator_resume_after: (!no_operator).then_some(operator_resume_after),
            })?;
            print!("{}", gpmp_hil::rig::process_cell::timing_report(&s));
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
    }
}
