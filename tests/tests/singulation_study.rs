//! Across crates: core's planner driving hil's simulated world.

use gpmp_core::capacity::{CELLS, RAYS};
use gpmp_core::geometry::object::object_distance;
use gpmp_core::plan::select::{select_greedy, PlannerConfig, Scratch, TieBreak};
use gpmp_core::task::Task;
use gpmp_hil::studies::singulation::{run_study, write_outputs, Design, StudyConfig};
use gpmp_hil::world::sim::{run_episode, EpisodeConfig, Method, World};
use gpmp_hil::world::tabletop::{random_scene, Size, CATALOGUE};
use rand_chacha::rand_core::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// GPMP and the random agent solve small study scenes, and solved means solved in the true
/// world: every pair of true objects e_s apart, almost nothing left unseen.
#[test]
fn both_methods_solve_small_scenes_in_the_true_world() {
    let cfg = EpisodeConfig::default();
    let mut scratch: Box<Scratch<CELLS, RAYS>> = Box::new(Scratch::new());
    for index in 0..3 {
        let scene = random_scene(Size::Small, 4, index, 1).unwrap();
        for method in [Method::Gpmp, Method::Random] {
            let mut rng = ChaCha8Rng::seed_from_u64(10 + index as u64);
            let mut last = None;
            let out = run_episode(&scene, method, &cfg, &mut rng, &mut scratch, |w, _| {
                last = Some((w.truth.clone(), w.belief.occluded_count(), w.known.len()));
            })
            .unwrap();
            assert!(out.solved, "scene {index} {method:?}: {:?}", out.stopped);
            assert!(out.actions >= 1);
            let (truth, occluded, known) = last.unwrap();
            assert_eq!(known, 4, "every object was found");
            assert!(occluded < cfg.task.v_max_unknown);
            for i in 0..truth.len() {
                for j in (i + 1)..truth.len() {
                    assert!(object_distance(truth.get(i), truth.get(j)) >= cfg.task.e_s);
                }
            }
        }
    }
}

/// A pick-and-place lands at the chosen pose plus the Gaussian error: exactly there with
/// σ = 0, within a few σ otherwise, orientation and height kept.
#[test]
fn placement_error_is_gaussian_around_the_target() {
    let scene = random_scene(Size::Large, 4, 0, 1).unwrap();
    let cfg = EpisodeConfig::default();
    let mut scratch: Box<Scratch<CELLS, RAYS>> = Box::new(Scratch::new());
    for sigma in [0.0f32, 0.005] {
        let mut world = World::new(&scene).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let first = TieBreak::<ChaCha8Rng>::First;
        let (a, _) = select_greedy(
            &world.belief,
            &world.known,
            &scene.camera,
            &cfg.task,
            &PlannerConfig::default(),
            &mut scratch,
            first,
        )
        .unwrap()
        .unwrap();
        let target = a.action.target(&world.known);
        let landed = world.execute(&a.action, sigma, &mut rng).unwrap();
        let d = landed.pose.translation.vector - target.pose.translation.vector;
        assert_eq!(d.z, 0.0);
        assert_eq!(landed.pose.rotation, target.pose.rotation);
        if sigma == 0.0 {
            assert_eq!(d.norm(), 0.0);
        } else {
            assert!(d.norm() > 0.0 && d.norm() < 5.0 * sigma, "{d:?}");
        }
        // The belief after executing is closed again: the planner's fast path may run on it.
        assert!(gpmp_core::plan::reference::is_closed(
            &world.belief,
            &world.known,
            &scene.camera
        ));
        assert!(
            !cfg.task.is_complete(&world.belief, &world.known) || world.belief.occluded_count() < 5
        );
    }
}

/// A reduced study writes the documented outputs.
#[test]
fn a_one_repetition_study_writes_its_outputs() {
    let cfg = StudyConfig {
        reps: 1,
        seed: 5,
        jobs: 2,
        episode: EpisodeConfig::default(),
        design: Design::thesis(),
        progress: false,
    };
    let runs = run_study(&cfg).unwrap();
    assert_eq!(runs.len(), 2 * 3 * 5 * 2);
    let dir = std::env::temp_dir().join(format!("gpmp-study-{}", std::process::id()));
    let summary = write_outputs(&runs, &cfg, &dir, 1.0).unwrap();
    let csv = std::fs::read_to_string(dir.join("results.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some("size,objects,scene,rep,method,actions,solved,select_ms_mean,kinematics,plan_ms_mean,collisions,jaw_contacts,perception,phantom_picks,placed_on_objects,placed_in_occluded,cause")
    );
    assert_eq!(lines.count(), runs.len());
    for f in [
        "summary.md",
        "fig4_4_objects.png",
        "fig4_5_size.png",
        "fig4_6_method.png",
        "fig4_7_method_size.png",
        "fig4_8_method_objects.png",
        "belief_large6_scene0.png",
    ] {
        assert!(
            std::fs::metadata(dir.join(f))
                .map(|m| m.len() > 1000)
                .unwrap_or(false),
            "{f} missing or empty"
        );
    }
    for section in [
        "Table 4.1",
        "Table 4.2",
        "| M |",
        "| M*N |",
        "| Error |",
        "findings",
    ] {
        assert!(summary.contains(section), "summary lacks {section}");
    }
    // The same seed gives the same runs, whatever the threads did.
    let again = run_study(&StudyConfig {
        jobs: 1,
        ..cfg.clone()
    })
    .unwrap();
    let key = |r: &gpmp_hil::studies::singulation::Run| {
        (
            r.size, r.objects, r.scene, r.rep, r.method, r.actions, r.solved,
        )
    };
    assert_eq!(
        runs.iter().map(key).collect::<Vec<_>>(),
        again.iter().map(key).collect::<Vec<_>>()
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The extended study's design: the large table only, the counts asked for, the scenes holding
/// the first N catalogue objects; its summary leaves out what needs both sizes (the figures by
/// size, the thesis's ANOVA and findings).
#[test]
fn an_extended_study_runs_the_large_table_with_more_objects() {
    let cfg = StudyConfig {
        reps: 1,
        seed: 2,
        jobs: 2,
        episode: EpisodeConfig::default(),
        design: Design::extended(&[8, 12]),
        progress: false,
    };
    let runs = run_study(&cfg).unwrap();
    assert_eq!(runs.len(), 2 * 5 * 2);
    assert!(runs.iter().all(|r| r.size == Size::Large));
    assert_eq!(runs.iter().filter(|r| r.objects == 12).count(), 10);
    let scenes = gpmp_hil::studies::singulation::design_scenes(2, &cfg.design).unwrap();
    for ((_, n, _), scene) in &scenes {
        assert_eq!(scene.objects.len(), *n);
        let names: Vec<&str> = scene.objects.iter().map(|o| o.name.as_str()).collect();
        let first: Vec<&str> = CATALOGUE[..*n].iter().map(|(name, _)| *name).collect();
        assert_eq!(names, first);
    }
    let dir = std::env::temp_dir().join(format!("gpmp-extended-{}", std::process::id()));
    let summary = write_outputs(&runs, &cfg, &dir, 1.0).unwrap();
    assert!(
        summary.contains("the extended study (large table, N = 8, 12)"),
        "{summary}"
    );
    assert!(summary.contains("10 scenes"), "{summary}");
    assert!(!summary.contains("Table 4.1") && !summary.contains("findings"));
    assert!(dir.join("belief_large12_scene0.png").exists());
    assert!(dir.join("fig4_8_method_objects.png").exists());
    assert!(!dir.join("fig4_5_size.png").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

/// A box resting on a wider box: the planner moves the one on top and has no action for the
/// one below while it carries it, whether the world is known or seen through the camera
/// (where the upper box's fit stands on the lower box's, not on the table).
#[test]
fn the_box_on_top_is_moved_before_the_one_it_rests_on() {
    use gpmp_core::geometry::math::Pose;
    use gpmp_core::geometry::object::{resting_on, MAX_OBJECTS};
    use gpmp_core::geometry::primitive::{Primitive, Shape};
    use gpmp_core::plan::select::count_actions;
    use gpmp_hil::world::scene::SceneObject;
    let mut scene = random_scene(Size::Large, 1, 0, 1).unwrap();
    let at = scene.objects[0].primitive.pose.translation.vector;
    let boxed = |size: [f32; 3], z: f32| SceneObject {
        name: String::from("box"),
        primitive: Primitive::new(Shape::Box { size }, Pose::translation(at.x, at.y, z)),
    };
    scene.objects = vec![
        boxed([0.16, 0.20, 0.06], 0.03),
        boxed([0.08, 0.10, 0.10], 0.11),
    ];
    let mut scratch: Box<Scratch<CELLS, RAYS>> = Box::new(Scratch::new());
    for perceived in [false, true] {
        let world = if perceived {
            World::new_perceived(&scene, 1).unwrap()
        } else {
            World::new(&scene).unwrap()
        };
        assert_eq!(
            world.known.len(),
            2,
            "perceived {perceived}: {:?}",
            world.known
        );
        let top = |k: usize| world.known.get(k).aabb().max.z;
        let (lower, upper) = if top(0) < top(1) { (0, 1) } else { (1, 0) };
        assert_eq!(resting_on(&world.known, lower), Some(upper));
        let mut per = [0usize; MAX_OBJECTS];
        let total = count_actions(
            &world.belief,
            &world.known,
            &PlannerConfig::default(),
            &mut scratch,
            &mut per,
        )
        .unwrap();
        assert_eq!(per[lower], 0, "perceived {perceived}");
        assert!(
            per[upper] > 0 && total == per[upper],
            "perceived {perceived}: {per:?}"
        );
    }
}
