//! `gpmp-hil perception-report`: segment rendered noisy frames of the study's scenes and score the primitives against the
//! truth, for gpmp's segmentation, the thesis's plain Algorithm 2 and each improvement.

use crate::cmd::args::*;
use anyhow::{bail, Context, Result};
use gpmp_hil::world::scene::Scene;
use std::path::PathBuf;
use std::time::Instant;

#[derive(clap::Args)]
pub struct Args {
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
}

impl Args {
    pub fn run(self) -> Result<()> {
        let Args {
            draws,
            seed,
            scenes,
            jobs,
            out,
        } = self;
        {
            if draws == 0 {
                bail!("--draws: must be at least 1");
            }
            let all = gpmp_hil::studies::singulation::study_scenes(seed)?;
            let list: Vec<(usize, Scene)> = all
                .into_values()
                .enumerate()
                .take(scenes.unwrap_or(usize::MAX))
                .collect();
            let jobs = jobs_or_cores(jobs);
            let configs = gpmp_hil::studies::perception_report::report_configs();
            let bar = indicatif::ProgressBar::new((list.len() * draws) as u64);
            let t0 = Instant::now();
            let figs = gpmp_hil::studies::perception_report::run_report(
                &configs, &list, draws, seed, jobs, &bar,
            );
            bar.finish_and_clear();
            let mut text = format!(
                "# Perception report\n\n{} scenes × {draws} noise draws, seed {seed}, {:.1} s on {jobs} thread(s). Visible objects: at least {} pixels in view.\n\n| configuration | observations | type right | median centre error | median dimension error | type flips | median ms/frame |\n|---|---:|---:|---:|---:|---:|---:|\n",
                list.len(),
                t0.elapsed().as_secs_f64(),
                gpmp_hil::studies::perception_report::MIN_VISIBLE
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
    }
}
