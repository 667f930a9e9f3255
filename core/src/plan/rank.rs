//! Ranking scored actions best first, stably and without allocating: insertion sort on short
//! blocks, then the blocks merged in place by rotations (SymMerge: P.-S. Kim and A. Kutzner,
//! "Stable minimum storage merging by symmetric comparisons", ESA 2004 — the scheme of Go's
//! `sort.Stable`). O(n log n) comparisons and O(n log² n) moves, recursion depth O(log n).

use crate::plan::select::Scored;

/// Block length the insertion sort handles before merging starts.
const BLOCK: usize = 20;

/// Whether `a` ranks strictly before `b`: a greater reward. A NaN reward ranks with neither.
fn before(a: &Scored, b: &Scored) -> bool {
    a.reward > b.reward
}

/// Sorts actions by reward, best first; actions of equal reward keep the order they had (a
/// stable sort), so a caller that shuffled them first breaks ties at random.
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
/// let mut list = [scored(2, 1.0), scored(1, 3.0), scored(0, 1.0)];
/// best_first(&mut list);
/// let order: Vec<usize> = list.iter().map(|s| s.action.object).collect();
/// assert_eq!(order, [1, 2, 0]);
/// ```
pub fn best_first(v: &mut [Scored]) {
    let n = v.len();
    let mut a = 0;
    while a < n {
        let b = (a + BLOCK).min(n);
        insertion_sort(&mut v[a..b]);
        a = b;
    }
    let mut size = BLOCK;
    while size < n {
        let mut a = 0;
        while a + size < n {
            let b = (a + 2 * size).min(n);
            sym_merge(v, a, a + size, b);
            a = b;
        }
        size *= 2;
    }
}

fn insertion_sort(v: &mut [Scored]) {
    for i in 1..v.len() {
        let mut j = i;
        while j > 0 && before(&v[j], &v[j - 1]) {
            v.swap(j, j - 1);
            j -= 1;
        }
    }
}

/// Merges the sorted runs `v[a..m]` and `v[m..b]` in place, stably.
fn sym_merge(v: &mut [Scored], a: usize, m: usize, b: usize) {
    if m - a == 1 {
        // One element on the left: insert it after every element of the right that ranks
        // strictly before it.
        let (mut i, mut j) = (m, b);
        while i < j {
            let h = (i + j) / 2;
            if before(&v[h], &v[a]) {
                i = h + 1;
            } else {
                j = h;
            }
        }
        v[a..i].rotate_left(1);
        return;
    }
    if b - m == 1 {
        // One element on the right: insert it before the first element of the left that it
        // ranks strictly before.
        let (mut i, mut j) = (a, m);
        while i < j {
            let h = (i + j) / 2;
            if !before(&v[m], &v[h]) {
                i = h + 1;
            } else {
                j = h;
            }
        }
        v[i..=m].rotate_right(1);
        return;
    }
    let mid = (a + b) / 2;
    let n = mid + m;
    let (mut start, mut r) = if m > mid { (n - b, mid) } else { (a, m) };
    let p = n - 1;
    while start < r {
        let c = (start + r) / 2;
        if !before(&v[p - c], &v[c]) {
            start = c + 1;
        } else {
            r = c;
        }
    }
    let end = n - start;
    if start < m && m < end {
        v[start..end].rotate_left(m - start);
    }
    if a < start && start < mid {
        sym_merge(v, a, start, mid);
    }
    if mid < end && end < b {
        sym_merge(v, mid, end, b);
    }
}
