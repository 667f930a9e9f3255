//! The world seen through the simulated camera (the closed loop): the belief and the
//! known objects come from rendered noisy frames, segmentation and Algorithm 3 — never from the
//! true objects, which only the renderer and the safety counts look at.

use anyhow::{anyhow, Context, Result};
use gpmp_adapter::cmd::segment::Buffers;
use gpmp_core::belief::sensor::SensorModel;
use gpmp_core::belief::Belief;
use gpmp_core::geometry::distance::gjk_distance;
use gpmp_core::geometry::object::{Object, ObjectSet};
use gpmp_core::perception::cloud::DepthFrame;
use gpmp_core::perception::free_space::belief_from_depth;
use gpmp_core::perception::segment::{objects_of, SegmentConfig};
use gpmp_core::perception::update::{Acted, Observation, UpdateConfig, UpdateReport};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::world::render::{full_camera, render, Frame};
use crate::world::scene::Scene;
use gpmp_core::capacity::CELLS;

/// No true object answers to a known one.
pub const NO_TRUTH: usize = usize::MAX;

/// Counts of what must never happen, over an episode.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Safety {
    /// Picks of a known object no true object answers to.
    pub phantom_picks: usize,
    /// Placements whose planned place meets a true object.
    pub placed_on_objects: usize,
    /// Placements whose planned place holds an occluded cell of the belief.
    pub placed_in_occluded: usize,
}

impl Safety {
    /// All of them.
    pub fn total(&self) -> usize {
        self.phantom_picks + self.placed_on_objects + self.placed_in_occluded
    }
}

impl std::ops::Add for Safety {
    type Output = Safety;
    fn add(self, o: Safety) -> Safety {
        Safety {
            phantom_picks: self.phantom_picks + o.phantom_picks,
            placed_on_objects: self.placed_on_objects + o.placed_on_objects,
            placed_in_occluded: self.placed_in_occluded + o.placed_in_occluded,
        }
    }
}

/// The camera, its last frame and the update's buffers.
pub struct Perception {
    bufs: Buffers,
    frame: Frame,
    noise: ChaCha8Rng,
    model: SensorModel,
    /// Settings of the update.
    pub update: UpdateConfig,
    /// What went wrong, counted.
    pub safety: Safety,
    /// The last update's report.
    pub last: Option<UpdateReport>,
}

fn depth_frame(f: &Frame) -> DepthFrame<'_> {
    DepthFrame {
        depth: &f.depth,
        camera: f.camera,
        scale: 0.001,
        free_to: &[],
    }
}

impl Perception {
    /// The first look at `truth`: segmentation gives the known objects, the frame the belief.
    pub fn first_view(
        scene: &Scene,
        truth: &ObjectSet,
        seed: u64,
    ) -> Result<(Self, ObjectSet, Box<Belief<CELLS>>)> {
        let model = SensorModel::default();
        let mut noise = ChaCha8Rng::seed_from_u64(seed ^ 0x5ee_d1e);
        let frame = render(scene, truth, &full_camera(scene), Some(&mut noise), &model);
        let mut bufs = Buffers::new(640, 480);
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5e9);
        let df = depth_frame(&frame);
        let (fits, _) = bufs
            .segment(&df, &SegmentConfig::default(), &mut rng)
            .context("segmentation")?;
        let fits = objects_of(&fits);
        let belief = Box::new(
            belief_from_depth::<CELLS>(&df, &bufs.mask, scene.grid, &fits).context("belief")?,
        );
        let mut known = ObjectSet::new();
        for f in &fits {
            known
                .push(Object::single(f.primitive))
                .map_err(|_| anyhow!("more fits than the object set holds"))?;
        }
        Ok((
            Self {
                bufs,
                frame,
                noise,
                model,
                update: UpdateConfig::default(),
                safety: Safety::default(),
                last: None,
            },
            known,
            belief,
        ))
    }

    /// Looks again after the world changed and updates `known` and `belief` (Algorithm 3);
    /// `acted` is what the robot did.
    pub fn look_again(
        &mut self,
        scene: &Scene,
        truth: &ObjectSet,
        known: &mut ObjectSet,
        belief: &mut Belief<CELLS>,
        acted: Option<&Acted>,
        rng: &mut ChaCha8Rng,
    ) -> Result<()> {
        let cur = render(
            scene,
            truth,
            &full_camera(scene),
            Some(&mut self.noise),
            &self.model,
        );
        let report = self
            .bufs
            .update_state(
                &Observation {
                    before: depth_frame(&self.frame),
                    after: depth_frame(&cur),
                    acted,
                },
                known,
                belief,
                &self.update,
                rng,
            )
            .context("state update")?;
        self.frame = cur;
        self.last = Some(report);
        Ok(())
    }
}

/// For each known object, the true object it stands for: the one its primitives meet or come
/// nearest to within 3 cm, else [`NO_TRUTH`].
pub fn match_truth(known: &ObjectSet, truth: &ObjectSet) -> Vec<usize> {
    known
        .iter()
        .map(|k| {
            (0..truth.len())
                .map(|t| {
                    let d = k
                        .primitives()
                        .flat_map(|p| truth.get(t).primitives().map(move |q| gjk_distance(&p, &q)))
                        .fold(f32::INFINITY, f32::min);
                    (t, d)
                })
                .filter(|&(_, d)| d <= 0.03)
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .map_or(NO_TRUTH, |(t, _)| t)
        })
        .collect()
}
