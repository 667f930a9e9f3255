//! `gpmp-hil`: the simulated world of the thesis's study and its experiments.

mod cmd;

use std::process::ExitCode;

use anyhow::Result;
use clap::{Parser, Subcommand};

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

#[derive(Subcommand)]
enum Cmd {
    /// The arm's joints and gripper as simulated CiA 402 drives on a CAN interface, and the
    /// world that answers them (published for `gpmp-hil camera`). Stops on SIGINT/SIGTERM.
    Drives(cmd::drives::Args),
    /// A camera driver: renders the world of `gpmp-hil drives` (or replays recorded PNGs) and
    /// publishes depth frames over iceoryx2 in the adapter's frame type.
    Camera(cmd::camera::Args),
    /// The whole loop as processes on a CAN interface: `gpmp-hil drives`, `gpmp-hil camera`,
    /// `candump -L` and the adapter `gpmp run`, until the adapter ends (or --timeout). Shows the
    /// adapter's progress; writes the config used, every log, the candump log, the world's
    /// report, the bus checked against CiA 402 (summary.json) and timing.md into --out. Exits 0
    /// when the task completed, the bus was clean and the true objects end singulated with no
    /// collision. Needs the interface up (hil/run-cell.sh brings
    /// one up in a VM where the kernel has no vcan).
    Cell(cmd::cell::Args),
    /// The full-factorial study of 4.2: 2 sizes × 3 object counts × 5 scenes × reps × 2 methods;
    /// with `--task groceries`, 3.8's task on 20 scenes of 6–9 groceries, GPMP (with α and β,
    /// and with both 0) against random.
    Experiment(cmd::experiment::Args),
    /// Solve one groceries scene (3.8) with GPMP, printing every action and writing a picture
    /// like Fig. 3.7 per step (counter and cabinet).
    Groceries(cmd::groceries::Args),
    /// Solve one scene, printing every action and writing a picture per step.
    Singulate(cmd::singulate::Args),
    /// Segment rendered noisy frames of the study's scenes and score the primitives against the
    /// truth, for gpmp's segmentation, the thesis's plain Algorithm 2 and each improvement.
    PerceptionReport(cmd::perception_report::Args),
    /// Perception on real labelled frames (the mOSD learn set's organized PCD clouds): objects
    /// found, pixel precision and recall against the labels, labelled points the belief
    /// calls free; per category and per frame.
    OsdReport(cmd::osd_report::Args),
    /// Plan pick-and-places for GPMP's best actions on the large N = 6 scenes with the default
    /// budget and a long one: planning time and completeness.
    MotionReport(cmd::motion_report::Args),
    /// Render one depth frame of a scene (the simulated camera) into a folder: depth.png,
    /// camera_info.yaml, camera_pose.txt and the true primitives as truth.json.
    Render(cmd::render::Args),
    /// Pictures of the arm's planning: the grasp candidates of each primitive (Fig. 3.5) and the
    /// pick-and-place of GPMP's first action on a scene, drawn over the belief.
    ArmPictures(cmd::arm_pictures::Args),
    /// Write one of the study's scenes as a TOML scene file (a template for your own).
    Scene(cmd::scene::Args),
    /// The adapter's CAN cycle alone against the drives on a CAN interface (an independent
    /// stack's, a real cell's): setup, enabling, a short motion of every axis, the end of a
    /// run (or, with --abandon, a cycle that simply stops). Writes what it saw as JSON.
    MasterCheck(cmd::master_check::Args),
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
        Cmd::Drives(a) => a.run(),
        Cmd::Camera(a) => a.run(),
        Cmd::Cell(a) => a.run(),
        Cmd::Experiment(a) => a.run(),
        Cmd::Groceries(a) => a.run(),
        Cmd::Singulate(a) => a.run(),
        Cmd::PerceptionReport(a) => a.run(),
        Cmd::OsdReport(a) => a.run(),
        Cmd::MotionReport(a) => a.run(),
        Cmd::Render(a) => a.run(),
        Cmd::ArmPictures(a) => a.run(),
        Cmd::Scene(a) => a.run(),
        Cmd::MasterCheck(a) => a.run(),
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
