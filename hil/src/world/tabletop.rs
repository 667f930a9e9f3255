//! The simulation study of 4.2 in the simulator: scenes built from core's study definition.

use anyhow::{bail, Result};
use gpmp_core::scenes::tabletop::{camera_for, grid_for, random_objects, scene_seed};
pub use gpmp_core::scenes::tabletop::{Size, CATALOGUE, OBJECT_COUNTS, VOXEL};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::world::scene::{Scene, SceneObject};

/// Random scene `index` of the (size, n) cell: a function of (size, n, index, seed).
pub fn random_scene(size: Size, n: usize, index: usize, seed: u64) -> Result<Scene> {
    let grid = grid_for(size);
    let camera = camera_for(&grid);
    let mut rng = ChaCha8Rng::seed_from_u64(scene_seed(seed, size, n, index));
    let objects = match random_objects(size, n, &mut rng) {
        Ok(o) => o,
        Err(e) => bail!(
            "objects: cannot build a {} scene of {n} objects ({e:?}); the study has 1 to {}",
            size.name(),
            CATALOGUE.len()
        ),
    };
    Ok(Scene {
        grid,
        camera,
        objects: objects
            .iter()
            .map(|(name, p)| SceneObject {
                name: name.to_string(),
                primitive: *p,
            })
            .collect(),
        fixtures: Vec::new(),
        supports: Default::default(),
    })
}
