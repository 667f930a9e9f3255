//! `gpmp-hil arm-pictures`: pictures of the arm's planning: the grasp candidates of each primitive (Fig. 3.5) and the
//! pick-and-place of GPMP's first action on a scene, drawn over the belief.

use crate::cmd::args::*;
use anyhow::{bail, Context, Result};
use gpmp_core::capacity::{CELLS, RAYS};
use rand::SeedableRng;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    scene: SceneArgs,
    #[arg(long)]
    out: PathBuf,
}

impl Args {
    pub fn run(self) -> Result<()> {
        let Args { scene, out } = self;
        {
            let sc = scene.load()?;
            std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(scene.study.seed);
            let arm = gpmp_core::scenes::tabletop::arm_for(&sc.grid, &mut rng)
                .ok_or_else(|| anyhow::anyhow!("the arm cannot reach its home over this scene"))?;
            gpmp_hil::report::arm_picture::save(
                &gpmp_hil::report::arm_picture::grasp_candidates_image(&arm.grasp),
                &out.join("grasp_candidates.png"),
            )?;
            let world = gpmp_hil::world::sim::World::new(&sc)?;
            let mut scratch: Box<gpmp_core::plan::select::Scratch<CELLS, RAYS>> =
                Box::new(gpmp_core::plan::select::Scratch::new());
            let mut scored = Vec::new();
            gpmp_core::plan::select::scored_actions(
                &world.belief,
                &world.known,
                &sc.camera,
                &gpmp_core::task::singulation::Singulation::default(),
                &gpmp_core::plan::select::PlannerConfig::default(),
                &mut scratch,
                &mut scored,
            )
            .context("action selection")?;
            gpmp_core::plan::rank::best_first(&mut scored);
            let ranked: Vec<_> = scored.iter().map(|s| s.action).collect();
            let mut rig = gpmp_hil::world::motion::ArmRig::new(arm);
            let (found, ex) = rig.plan_first(&world.belief, &world.known, &ranked, &mut rng);
            let Some((action, plan)) = found else {
                bail!("no action of this scene can be carried out by the arm");
            };
            gpmp_hil::report::arm_picture::save(
                &gpmp_hil::report::arm_picture::pick_place_image(&world.belief, &rig.arm, &plan),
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
    }
}
