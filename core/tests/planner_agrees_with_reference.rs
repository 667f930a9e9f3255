//! The fast planner's rewards equal the straightforward reference's (copy x̃, apply the action,
//! re-trace every ray) on randomised scenes, before and after actions are executed.

mod common;

use common::*;
use gpmp_core::belief::Belief;
use gpmp_core::plan::reference;
use gpmp_core::plan::select::{
    evaluate_actions, select_greedy, PlannerConfig, Scored, Scratch, TieBreak,
};
use gpmp_core::task::singulation::Singulation;

#[test]
fn fast_rewards_equal_reference_rewards_on_random_scenes() {
    let (grid, cam) = small_world();
    let task = Singulation::default();
    let mut scratch: Box<Scratch<CELLS, RAYS>> = Box::new(Scratch::new());
    let mut compared = 0;
    let mut blocked_cases = 0;
    for seed in 0..12u64 {
        let mut rng = Rng::new(seed);
        let n = 2 + (seed % 3) as usize;
        let mut objects = random_objects(&mut rng, n, &grid);
        let (mut belief, _) = Belief::<CELLS>::init(grid, &cam, &objects).unwrap();
        for step in 0..3 {
            assert!(
                reference::is_closed(&belief, &objects, &cam),
                "seed {seed} step {step}: belief not closed"
            );
            let cfg = PlannerConfig {
                margin_cells: (seed % 2) as u8,
                ..PlannerConfig::default()
            };
            let mut scored: Vec<Scored> = Vec::new();
            evaluate_actions(&belief, &objects, &cam, &task, &cfg, &mut scratch, |s| {
                scored.push(*s)
            })
            .unwrap();
            assert!(!scored.is_empty());
            // Every action of a few objects in full, and a deterministic sample of the rest.
            let stride = (scored.len() / 150).max(1);
            let mut best_fast = f32::NEG_INFINITY;
            let mut best_ref = f32::NEG_INFINITY;
            for (i, s) in scored.iter().enumerate() {
                best_fast = best_fast.max(s.reward);
                if i % stride != 0 {
                    continue;
                }
                let (r, v) = reference::reward(&belief, &objects, &cam, &task, &s.action);
                assert_eq!(
                    s.revealed, v,
                    "seed {seed} step {step} action {:?}: revealed",
                    s.action
                );
                assert!(
                    (s.reward - r).abs() <= 1e-4 * r.abs().max(1.0),
                    "seed {seed} step {step}: reward {} vs {r}",
                    s.reward
                );
                best_ref = best_ref.max(r);
                compared += 1;
                let base = scored
                    .iter()
                    .filter(|o| o.action.object == s.action.object)
                    .map(|o| o.revealed)
                    .max()
                    .unwrap();
                if s.revealed < base {
                    blocked_cases += 1;
                }
            }
            // Execute the fast planner's best action exactly (no noise) and go on from there.
            let best = scored
                .iter()
                .copied()
                .fold(None::<Scored>, |b, s| {
                    if b.is_none_or(|b| s.reward > b.reward) {
                        Some(s)
                    } else {
                        b
                    }
                })
                .unwrap();
            let (next, after) = reference::predict(&belief, &objects, &cam, &best.action);
            assert_eq!(
                belief.occluded_count() - next.occluded_count(),
                best.revealed
            );
            belief = next;
            objects = after;
        }
    }
    assert!(compared > 1000, "compared {compared}");
    // The placed object blocking some of the revealed rays must have been exercised.
    assert!(
        blocked_cases > 20,
        "only {blocked_cases} actions where the placement hides part of the revealed volume"
    );
}

#[test]
fn greedy_choice_matches_reference_choice() {
    let (grid, cam) = small_world();
    let task = Singulation::default();
    let cfg = PlannerConfig::default();
    let mut scratch: Box<Scratch<CELLS, RAYS>> = Box::new(Scratch::new());
    for seed in 100..104u64 {
        let mut rng = Rng::new(seed);
        let objects = random_objects(&mut rng, 3, &grid);
        let (belief, _) = Belief::<CELLS>::init(grid, &cam, &objects).unwrap();
        let first = TieBreak::<rand_chacha::ChaCha8Rng>::First;
        let (fast, _) = select_greedy(&belief, &objects, &cam, &task, &cfg, &mut scratch, first)
            .unwrap()
            .unwrap();
        let (_, r, _) =
            reference::select_greedy(&belief, &objects, &cam, &task, &cfg, &mut scratch)
                .unwrap()
                .unwrap();
        assert!(
            (fast.reward - r).abs() <= 1e-4 * r.abs().max(1.0),
            "seed {seed}: fast best {} vs reference best {r}",
            fast.reward
        );
    }
}

/// With almost no room for the reveal entries every blocked ray is walked through the grid
/// again; the rewards must not change.
#[test]
fn retraced_rays_give_the_same_rewards() {
    let (grid, cam) = small_world();
    let task = Singulation::default();
    let cfg = PlannerConfig::default();
    let mut roomy: Box<Scratch<CELLS, RAYS>> = Box::new(Scratch::new());
    let mut tight: Box<Scratch<CELLS, RAYS, 64>> = Box::new(Scratch::new());
    for seed in 200..206u64 {
        let mut rng = Rng::new(seed);
        let objects = random_objects(&mut rng, 3, &grid);
        let (belief, _) = Belief::<CELLS>::init(grid, &cam, &objects).unwrap();
        let mut a: Vec<Scored> = Vec::new();
        let mut b: Vec<Scored> = Vec::new();
        evaluate_actions(&belief, &objects, &cam, &task, &cfg, &mut roomy, |s| {
            a.push(*s)
        })
        .unwrap();
        evaluate_actions(&belief, &objects, &cam, &task, &cfg, &mut tight, |s| {
            b.push(*s)
        })
        .unwrap();
        assert_eq!(a, b);
    }
    assert_eq!(
        roomy.rays_retraced(),
        0,
        "the default storage keeps every ray"
    );
    assert!(
        tight.rays_retraced() > 0,
        "64 entries must leave some rays to be re-traced"
    );
}
