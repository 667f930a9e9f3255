//! Across crates: the arm and the camera together — core's planner and motion planning on
//! what hil's simulated camera shows, every trajectory sample checked against the true world.

use gpmp_core::capacity::{CELLS, RAYS};
use gpmp_core::plan::select::Scratch;
use gpmp_hil::studies::singulation::run_seed;
use gpmp_hil::world::sim::{run_episode, EpisodeConfig, Method, Outcome};
use gpmp_hil::world::tabletop::{random_scene, Size};
use rand_chacha::rand_core::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// GPMP's repetition `rep` of the experiment (seed 1) on study scene `index` of `n` objects,
/// through the camera with the arm.
fn through_the_camera(
    size: Size,
    n: usize,
    index: usize,
    rep: usize,
    scratch: &mut Scratch<CELLS, RAYS>,
) -> Outcome {
    let scene = random_scene(size, n, index, 1).unwrap();
    let cfg = EpisodeConfig {
        kinematics: true,
        ..EpisodeConfig::default()
    }
    .with_perception(true);
    let mut rng = ChaCha8Rng::seed_from_u64(run_seed(1, size, n, index, rep, Method::Gpmp));
    run_episode(&scene, Method::Gpmp, &cfg, &mut rng, scratch, |_, _| {}).unwrap()
}

/// The study's small N = 6 scene 1, GPMP's five repetitions of the experiment (seed 1) through
/// the camera with the arm: no trajectory sample meets a true object, nothing is picked where
/// there is nothing, nothing is put on a true object or over unseen cells. Here, once, a
/// lifted box swung sideways into a neighbour the camera had only partly seen.
#[test]
fn small_six_scene_one_through_the_camera_touches_nothing() {
    let mut scratch: Box<Scratch<CELLS, RAYS>> = Box::new(Scratch::new());
    for rep in 0..5 {
        let out = through_the_camera(Size::Small, 6, 1, rep, &mut scratch);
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

/// The extended study's large N = 12 scene 0, GPMP's first two repetitions (seed 1) through the
/// camera with the arm: no trajectory sample meets a true object. Here the jaws closing on the
/// cracker box once met a sugar box whose top the camera saw only after the wood block was
/// moved: a ray beside its returns had freed their cell, and no fit explained them.
#[test]
fn large_twelve_scene_zero_through_the_camera_touches_nothing() {
    let mut scratch: Box<Scratch<CELLS, RAYS>> = Box::new(Scratch::new());
    for rep in 0..2 {
        let out = through_the_camera(Size::Large, 12, 0, rep, &mut scratch);
        assert!(out.actions >= 2, "rep {rep}: {:?}", out.stopped);
        assert_eq!(
            out.collisions, 0,
            "rep {rep}: trajectory samples in contact"
        );
    }
}

/// Two runs of the thesis's study (seed 1, GPMP, through the camera with the arm) that once
/// touched a true object: large N = 5 scene 2 rep 1, where the first view fitted a 1.4 cm
/// sliver box to the coffee can and the arm took the can by it; small N = 5 scene 3 rep 4,
/// where a put-down cracker box was relocated by a fit of part of it, 4 cm off, and carried
/// from there into the sugar box. Neither touches anything now.
#[test]
fn study_runs_that_once_touched_touch_nothing() {
    let mut scratch: Box<Scratch<CELLS, RAYS>> = Box::new(Scratch::new());
    for (size, n, index, rep) in [(Size::Large, 5, 2, 1), (Size::Small, 5, 3, 4)] {
        let out = through_the_camera(size, n, index, rep, &mut scratch);
        assert!(
            out.actions >= 2,
            "{size:?} {n} {index} {rep}: {:?}",
            out.stopped
        );
        assert_eq!(out.collisions, 0, "{size:?} {n} {index} {rep}: contact");
        assert_eq!(
            out.safety.unwrap().total(),
            0,
            "{size:?} {n} {index} {rep}: unsafe"
        );
    }
}

/// The study runs (seed 1, GPMP, through the camera with the arm) whose open jaws once came
/// down on the object they went for: each time the first view had fitted it short of its
/// size, because another object hid part of it (the coffee can behind the cracker box, the
/// cracker box behind the wood block), and the fit stayed so once that one was moved away; or
/// a put-down soup can took a fit of part of it at its new place (small N = 6 scene 1 rep 3).
/// No sample meets any true object now, the one handled included.
#[test]
fn study_runs_whose_jaws_met_their_object_touch_nothing() {
    let mut scratch: Box<Scratch<CELLS, RAYS>> = Box::new(Scratch::new());
    for (size, n, index, rep) in [
        (Size::Large, 5, 2, 2),
        (Size::Large, 6, 2, 1),
        (Size::Large, 6, 2, 2),
        (Size::Small, 5, 0, 0),
        (Size::Small, 6, 1, 3),
    ] {
        let out = through_the_camera(size, n, index, rep, &mut scratch);
        assert!(
            out.actions >= 2,
            "{size:?} {n} {index} {rep}: {:?}",
            out.stopped
        );
        assert_eq!(
            (out.collisions, out.jaw_contacts),
            (0, 0),
            "{size:?} {n} {index} {rep}: contact"
        );
    }
}
