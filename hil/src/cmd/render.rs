//! `gpmp-hil render`: render one depth frame of a scene (the simulated camera) into a folder: depth.png,
//! camera_info.yaml, camera_pose.txt and the true primitives as truth.json.

use crate::cmd::args::*;
use anyhow::{Context, Result};
use rand::SeedableRng;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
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
}

impl Args {
    pub fn run(self) -> Result<()> {
        let Args {
            scene,
            no_noise,
            moved,
            noise_seed,
            out,
        } = self;
        {
            let mut sc = scene.load()?;
            if let Some(m) = &moved {
                move_object(&mut sc, m)?;
            }
            let seed = noise_seed.unwrap_or(scene.study.seed);
            std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
            let cam = gpmp_hil::world::render::full_camera(&sc);
            let truth = sc.object_set();
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let model = gpmp_core::belief::sensor::SensorModel::default();
            let noise: Option<&mut dyn rand::RngCore> =
                if no_noise { None } else { Some(&mut rng) };
            let frame = gpmp_hil::world::render::render(&sc, &truth, &cam, noise, &model);
            let k = cam.intrinsics;
            gpmp_adapter::formats::depth_png::write(
                &out.join("depth.png"),
                k.width as u32,
                k.height as u32,
                &frame.depth,
            )?;
            std::fs::write(
                out.join("camera_info.yaml"),
                gpmp_adapter::formats::camera_info::to_yaml(&k, "gpmp_sim"),
            )?;
            std::fs::write(
                out.join("camera_pose.txt"),
                gpmp_adapter::formats::pose::format(&cam.pose) + "\n",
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
                gpmp_adapter::formats::primitives_json::to_json(&prims),
            )?;
            println!(
                "wrote {} (camera pose {})",
                out.display(),
                gpmp_adapter::formats::pose::format(&cam.pose)
            );
            Ok(())
        }
    }
}
