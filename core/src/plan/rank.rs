//! Ranking scored actions best first, without allocating.

use core::cmp::Ordering;

use crate::plan::select::{Action, Scored};

/// Where an action stands in [`evaluate_actions`](crate::plan::select::evaluate_actions)'s
/// order: object, then surface, then the placement row by row.
fn enumeration_key(a: &Action) -> (usize, u8, u16, u16) {
    (a.object, a.support, a.column.1, a.column.0)
}

/// Sorts actions by reward, best first; actions of equal reward keep the planner's
/// enumeration order (object, surface, row, column), so a list in that order sorts exactly as
/// a stable sort by reward would. An incomparable (NaN) reward counts as equal to any other.
///
/// ```
/// use gpmp_core::plan::rank::best_first;
/// use gpmp_core::plan::select::{Action, Scored};
/// use gpmp_core::Vec3;
///
/// let scored = |object, reward| Scored {
///     action: Action { object, support: 0, column: (0, 0), translation: Vec3::zeros() },
///     reward,
///     revealed: 0,
/// };
/// let mut list = [scored(0, 1.0), scored(1, 3.0), scored(2, 1.0)];
/// best_first(&mut list);
/// let order: Vec<usize> = list.iter().map(|s| s.action.object).collect();
/// assert_eq!(order, [1, 0, 2]);
/// ```
pub fn best_first(scored: &mut [Scored]) {
    scored.sort_unstable_by(|a, b| {
        b.reward
            .partial_cmp(&a.reward)
            .unwrap_or(Ordering::Equal)
            .then_with(|| enumeration_key(&a.action).cmp(&enumeration_key(&b.action)))
    });
}
