//! largestConnectedComponent (Algorithm 2, line 7): the biggest 4-connected set of inlier
//! pixels, where neighbours also agree in depth (so two objects that touch in the image but
//! not in space stay apart).

/// Mask value of a pixel that is an inlier not yet visited.
pub const INLIER: u8 = 1;
const SEEN: u8 = 2;
const TAKEN: u8 = 3;

/// Finds the largest component among the pixels of `seeds` marked [`INLIER`] in `mask`, writes
/// its pixel indices to the front of `out` and returns how many. Neighbours join when their
/// depths differ by at most `jump` times the nearer one (the same both ways, so that the
/// components do not depend on where a fill starts). Every seed's mask entry is left non-zero;
/// the caller resets them. `out` must hold every pixel.
///
/// Each component is filled once, into `out` behind the largest so far (where the next one
/// overwrites it unless it is larger). [`largest_component_reference`] fills the largest again
/// instead; both give the same pixels in the same order.
pub fn largest_component(
    mask: &mut [u8],
    depth: &[u16],
    width: usize,
    seeds: &[u32],
    jump: f32,
    out: &mut [u32],
) -> usize {
    let n = mask.len().min(depth.len()).min(out.len());
    // The largest so far lies at out[best.1..best.1 + best.0]; the next fill goes behind it.
    let mut best = (0usize, 0usize);
    for &s in seeds {
        if (s as usize) < n && mask[s as usize] == INLIER {
            let at = best.1 + best.0;
            let size = flood_with(
                mask,
                depth,
                width,
                s,
                INLIER,
                SEEN,
                jump,
                &mut out[at..],
                |_| {},
            );
            if size > best.0 {
                best = (size, at);
            }
        }
    }
    out.copy_within(best.1..best.1 + best.0, 0);
    best.0
}

/// [`largest_component`] as Algorithm 2 says it: every component filled, then the largest
/// filled again into the front of `out`. The reference the faster one is tested against.
pub fn largest_component_reference(
    mask: &mut [u8],
    depth: &[u16],
    width: usize,
    seeds: &[u32],
    jump: f32,
    out: &mut [u32],
) -> usize {
    let n = mask.len().min(depth.len()).min(out.len());
    let mut best = (0usize, u32::MAX);
    for &s in seeds {
        if (s as usize) < n && mask[s as usize] == INLIER {
            let size = flood_with(mask, depth, width, s, INLIER, SEEN, jump, out, |_| {});
            if size > best.0 {
                best = (size, s);
            }
        }
    }
    if best.1 == u32::MAX {
        return 0;
    }
    flood_with(mask, depth, width, best.1, SEEN, TAKEN, jump, out, |_| {})
}

/// Breadth-first fill from `seed` over pixels marked `from`, marking them `to`; the visited
/// pixels end up in `queue[..returned]`. `edge(mark)` is called with the mark of every
/// neighbour of the fill that it does not take (`from` for one too far in depth; never `to`),
/// once per side it touches the fill.
// Per-pixel buffers passed apart, so that the borrows of the hot loop stay disjoint.
#[allow(clippy::too_many_arguments)]
pub(crate) fn flood_with(
    mask: &mut [u8],
    depth: &[u16],
    width: usize,
    seed: u32,
    from: u8,
    to: u8,
    jump: f32,
    queue: &mut [u32],
    mut edge: impl FnMut(u8),
) -> usize {
    // The image's whole rows; the queue may be shorter (then the fill stops when it is full).
    let width = width.max(1);
    let height = mask.len().min(depth.len()) / width;
    let n = width * height;
    let cap = queue.len();
    if cap == 0 || seed as usize >= n {
        return 0;
    }
    let (mut head, mut tail) = (0usize, 0usize);
    mask[seed as usize] = to;
    queue[tail] = seed;
    tail += 1;
    while head < tail {
        let i = queue[head] as usize;
        head += 1;
        let (u, v) = (i % width, i / width);
        let zi = depth[i] as f32;
        let mut visit = |j: usize| {
            if mask[j] == from && tail < cap {
                let zj = depth[j] as f32;
                if (zj - zi).abs() <= jump * zi.min(zj) {
                    mask[j] = to;
                    queue[tail] = j as u32;
                    tail += 1;
                } else {
                    edge(from);
                }
            } else if mask[j] != to {
                edge(mask[j]);
            }
        };
        if u > 0 {
            visit(i - 1);
        }
        if u + 1 < width {
            visit(i + 1);
        }
        if v > 0 {
            visit(i - width);
        }
        if v + 1 < height {
            visit(i + width);
        }
    }
    tail
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn one_fill_per_component_gives_what_the_reference_gives(
            (w, cells) in (1usize..24).prop_flat_map(|w| {
                (Just(w), proptest::collection::vec((any::<bool>(), 900u16..1100), w..w * 16))
            }),
            jump in 0.0f32..0.2,
        ) {
            let depth: heapless::Vec<u16, 384> = cells.iter().map(|c| c.1).collect();
            let mut mask: heapless::Vec<u8, 384> = cells.iter().map(|c| c.0 as u8).collect();
            let seeds: heapless::Vec<u32, 384> =
                (0..cells.len() as u32).filter(|&i| i % 3 != 1).collect();
            let mut reference_mask = mask.clone();
            let (mut out, mut reference_out) = ([0u32; 384], [0u32; 384]);
            let n = largest_component(&mut mask, &depth, w, &seeds, jump, &mut out[..cells.len()]);
            let m = largest_component_reference(
                &mut reference_mask,
                &depth,
                w,
                &seeds,
                jump,
                &mut reference_out[..cells.len()],
            );
            prop_assert_eq!(n, m);
            prop_assert_eq!(&out[..n], &reference_out[..m]);
        }
    }

    #[test]
    fn keeps_the_largest_and_splits_at_depth_jumps() {
        // 6 × 3 image: a block of 4 at depth 1000 next to a block of 5 at depth 1300.
        let w = 6;
        let depth = [
            1000, 1000, 1300, 1300, 1300, 0, 1000, 1000, 1300, 1300, 0, 0, 0, 0, 0, 0, 0, 0u16,
        ];
        let mut mask = [0u8; 18];
        let mut seeds = [0u32; 18];
        let mut ns = 0;
        for i in 0..18 {
            if depth[i] > 0 {
                mask[i] = INLIER;
                seeds[ns] = i as u32;
                ns += 1;
            }
        }
        let mut out = [0u32; 18];
        let n = largest_component(&mut mask, &depth, w, &seeds[..ns], 0.05, &mut out);
        assert_eq!(n, 5);
        out[..n].sort_unstable();
        assert_eq!(out[..n], [2, 3, 4, 8, 9]);
    }
}
