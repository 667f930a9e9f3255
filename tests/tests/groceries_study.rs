//! Across crates: core's groceries task (3.8) on the planner driving hil's simulated world —
//! what the groceries study must reach on the experiment's scenes, checked in the true world.

use gpmp_core::capacity::{CELLS, RAYS};
use gpmp_core::task::groceries::food_of;
use gpmp_hil::studies::groceries::{
    grocery_scene, grocery_task, run_groceries, run_study, write_study, STUDY_SCENES,
};
use gpmp_hil::world::sim::{EpisodeConfig, Method};

/// The experiment's 20 scenes: GPMP (with α, β and with both 0) puts every grocery on its own
/// shelf within the cap, in fewer actions than the random agent, which solves none and puts
/// fewer than a quarter of the groceries away; with β > 0 the shelves end at most half as
/// hidden as with β = 0; the study's files say so.
#[test]
fn gpmp_puts_every_grocery_away_and_beta_keeps_the_shelves_visible() {
    let cfg = EpisodeConfig::default();
    let rows = run_study(STUDY_SCENES, 1, 0.01, 0.002, &cfg, 2, |_| {}).unwrap();
    assert_eq!(rows.len(), 60);
    let of = |agent: &'static str| rows.iter().filter(move |r| r.agent == agent);
    for r in of("gpmp").chain(of("gpmp α=β=0")) {
        let e = &r.ending;
        assert!(
            e.outcome.solved,
            "scene {} {}: {:?}",
            r.scene, r.agent, e.outcome.stopped
        );
        assert_eq!(e.put_away, e.groceries, "scene {} {}", r.scene, r.agent);
        assert!(
            e.outcome.actions >= e.groceries,
            "one action per grocery at least"
        );
    }
    let mean = |agent: &'static str, f: &dyn Fn(&gpmp_hil::studies::groceries::Ending) -> f64| {
        of(agent).map(|r| f(&r.ending)).sum::<f64>() / of(agent).count() as f64
    };
    let actions = |e: &gpmp_hil::studies::groceries::Ending| e.outcome.actions as f64;
    assert!(mean("gpmp", &actions) < mean("random", &actions));
    assert_eq!(of("random").filter(|r| r.ending.outcome.solved).count(), 0);
    let (away, all): (usize, usize) = of("random").fold((0, 0), |(a, n), r| {
        (a + r.ending.put_away, n + r.ending.groceries)
    });
    assert!(4 * away < all, "random put {away} of {all} groceries away");
    // R_visibility is minus the hidden shelf cells.
    let vis = |e: &gpmp_hil::studies::groceries::Ending| e.visibility as f64;
    let (with_beta, without) = (mean("gpmp", &vis), mean("gpmp α=β=0", &vis));
    assert!(
        with_beta < 0.0 && 2.0 * with_beta > without,
        "R_visibility {with_beta} with β vs {without} without"
    );
    let dir = std::env::temp_dir().join(format!("gpmp-groceries-{}", std::process::id()));
    let md = write_study(&rows, 0.01, 0.002, &cfg, &dir, 0.0).unwrap();
    assert!(md.contains("| gpmp | 20/20 |"), "{md}");
    assert!(md.contains("| gpmp α=β=0 | 20/20 |"), "{md}");
    let csv = std::fs::read_to_string(dir.join("results.csv")).unwrap();
    assert_eq!(csv.lines().count(), 61);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Solved means solved in the true world: every true grocery wholly over its own shelf and
/// resting on it (on the cabinet's board, for the upper shelves), none meeting another.
#[test]
fn a_solved_scene_is_solved_in_the_true_world() {
    let scene = grocery_scene(3, 1).unwrap();
    let task = grocery_task(&scene, 0.01, 0.002).unwrap();
    let mut scratch: Box<gpmp_core::plan::select::Scratch<CELLS, RAYS>> =
        Box::new(gpmp_core::plan::select::Scratch::new());
    let mut truth = None;
    let e = run_groceries(
        &scene,
        Method::Gpmp,
        &task,
        &EpisodeConfig::default(),
        5,
        &mut scratch,
        |w, _| truth = Some(w.truth.clone()),
    )
    .unwrap();
    assert!(e.outcome.solved);
    let truth = truth.unwrap();
    let g = scene.grid;
    for (i, o) in truth.iter().enumerate() {
        let Some(f) = food_of(o) else { continue };
        let shelf = task.shelf_of(f);
        let (bb, area) = (o.aabb(), shelf.area(&g));
        assert!(
            (bb.min.z - area.min.z).abs() < 1e-3,
            "{i} rests on its shelf"
        );
        assert!(
            bb.min.x >= area.min.x && bb.max.x <= area.max.x,
            "{i} over its shelf"
        );
        assert!(
            bb.min.y >= area.min.y && bb.max.y <= area.max.y,
            "{i} over its shelf"
        );
        for (j, p) in truth
            .iter()
            .enumerate()
            .skip(i + 1)
            .filter(|(_, p)| !p.is_fixed())
        {
            assert!(
                gpmp_core::geometry::object::object_distance(o, p) > 0.0,
                "{i} and {j} meet"
            );
        }
    }
}

/// Bad weights are refused with the reason, not run.
#[test]
fn bad_weights_are_refused() {
    let scene = grocery_scene(0, 1).unwrap();
    let e = format!("{:#}", grocery_task(&scene, -1.0, 0.0).unwrap_err());
    assert!(e.contains("α and β"), "{e}");
    assert!(grocery_task(&scene, 0.0, f32::INFINITY).is_err());
}
