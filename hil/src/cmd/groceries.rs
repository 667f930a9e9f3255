//! `gpmp-hil groceries`: solve one groceries scene (3.8) with GPMP, printing every action and writing a picture
//! like Fig. 3.7 per step (counter and cabinet).

use crate::cmd::args::*;
use anyhow::{bail, Result};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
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
}

impl Args {
    pub fn run(self) -> Result<()> {
        let Args {
            scene,
            seed,
            run_seed,
            out,
            task,
        } = self;
        {
            let (cfg, alpha, beta) = task.groceries()?;
            let run =
                run_seed.unwrap_or_else(|| gpmp_hil::studies::groceries::run_seed(seed, scene, 0));
            let e = gpmp_hil::studies::groceries::solve_one(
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
    }
}
