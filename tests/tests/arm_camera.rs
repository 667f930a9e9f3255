//! Across crates: the arm and the camera together — core's planner and motion planning on
//! what hil's simulated camera shows, every trajectory sample checked against the true world.

use gpmp_core::capacity::{CELLS, RAYS};
use gpmp_core::plan::select::Scratch;
use gpmp_hil::studies::singulation::run_seed;
use gpmp_hil::world::sim::{run_episode, EpisodeConfig, Method};
use gpmp_hil::world::tabletop::{random_scene, Size};
use rand_chacha::rand_core::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The study's small N = 6 scene 1, GPMP's five repetitions of the experiment (seed 1) through
/// the camera with the arm: no trajectory sample meets a true object, nothing is picked where
/// there is nothing, nothing is put on a true object or over unseen cells. Here, once, a
/// lifted box swung sideways into a neighbour the camera had only partly seen.
#[test]
fn small_six_scene_one_through_the_camera_touches_nothing() {
    let scene = random_scene(Size::Small, 6, 1, 1).unwrap();
    let cfg = EpisodeConfig {
        kinematics: true,
        ..EpisodeConfig::default()
    }
    .with_perception(true);
    let mut scratch: Box<Scratch<CELLS, RAYS>> = Box::new(Scratch::new());
    for rep in 0..5 {
        let mut rng = ChaCha8Rng::seed_from_u64(run_seed(1, Size::Small, 6, 1, rep, Method::Gpmp));
        let out = run_episode(
            &scene,
            Method::Gpmp,
            &cfg,
            &mut rng,
            &mut scratch,
            |_, _| {},
        )
        .unwrap();
        assert!(
            out.actions >= 1,
            "rep {rep}: no action taken ({:?})",
            out.stopped
        );
        assert_eq!(
            out.collisions, 0,
            "rep {rep}: trajectory samples in contact"
        );
        let safety = out.safety.unwrap();
        assert_eq!(safety.phantom_picks, 0, "rep {rep}: picked nothing");
        assert_eq!(
            safety.placed_on_objects, 0,
            "rep {rep}: placed on a true object"
        );
        assert_eq!(
            safety.placed_in_occluded, 0,
            "rep {rep}: placed over unseen cells"
        );
    }
}
