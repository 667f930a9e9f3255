//! `plan::rank::best_first` (stable, in place, no allocation) against the standard library's
//! stable sort by reward, which it replaces in the core.

use gpmp_core::plan::rank::best_first;
use gpmp_core::plan::select::{Action, Scored};
use gpmp_core::Vec3;
use proptest::prelude::*;

/// Actions in any order, each with a reward drawn from a few values so that ties are common;
/// the translation tells every action apart, so the test sees where each one went.
fn actions() -> impl Strategy<Value = Vec<Scored>> {
    proptest::collection::vec((0usize..6, 0u8..6), 0..700).prop_map(|draws| {
        draws
            .into_iter()
            .enumerate()
            .map(|(k, (object, r))| Scored {
                action: Action {
                    object,
                    support: 0,
                    column: (0, 0),
                    translation: Vec3::new(k as f32, 0.0, 0.0),
                },
                reward: f32::from(r) * 0.5 - 1.0,
                revealed: u32::from(r),
            })
            .collect()
    })
}

proptest! {
    #[test]
    fn best_first_orders_as_a_stable_sort_by_reward(list in actions()) {
        let mut fast = list.clone();
        best_first(&mut fast);
        let mut reference = list;
        reference.sort_by(|a, b| b.reward.partial_cmp(&a.reward).unwrap());
        prop_assert_eq!(fast, reference);
    }
}
