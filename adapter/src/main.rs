//! `gpmp`: the process that runs on the robot's onboard computer.
//!
//! This first version reports the planner's fixed working memory; the camera input, CAN output
//! and task loop come with the adapter issue.

use clap::{Parser, Subcommand};
use gpmp_core::belief::Belief;
use gpmp_core::object::ObjectSet;
use gpmp_core::planner::Scratch;

/// Capacities the adapter builds its planner with: the large study task space (50 × 25 × 25
/// cells of 2 cm) fits, and a 160 × 120 ray camera.
const CELLS: usize = 32_768;
const RAYS: usize = 160 * 120;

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

#[derive(Subcommand)]
enum Cmd {
    /// Print the size of the planner's whole working state (fixed storage, no heap).
    Memory,
}

fn main() {
    match Cli::parse().cmd {
        Cmd::Memory => {
            let belief = core::mem::size_of::<Belief<CELLS>>();
            let scratch = core::mem::size_of::<Scratch<CELLS, RAYS>>();
            let objects = core::mem::size_of::<ObjectSet>();
            println!(
                "capacity: {CELLS} cells, {RAYS} rays, {} objects",
                gpmp_core::object::MAX_OBJECTS
            );
            println!("belief x̃        {belief:>8} B");
            println!("planner scratch {scratch:>8} B");
            println!("known objects   {objects:>8} B");
            let total = belief + scratch + objects;
            println!(
                "total           {total:>8} B ({:.1} KiB)",
                total as f64 / 1024.0
            );
        }
    }
}
