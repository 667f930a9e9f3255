//! largestConnectedComponent (Algorithm 2, line 7): the biggest 4-connected set of inlier
//! pixels, where neighbours also agree in depth (so two objects that touch in the image but
//! not in space stay apart).

/// Mask value of a pixel that is an inlier not yet visited.
pub const INLIER: u8 = 1;
const SEEN: u8 = 2;
const TAKEN: u8 = 3;

/// Finds the largest component among the pixels of `seeds` marked [`INLIER`] in `mask`, writes
/// its pixel indices to the front of `out` and returns how many. Neighbours join when their
/// depths differ by at most `jump` times the depth. Every seed's mask entry is left non-zero;
/// the caller resets them. `out` must hold every pixel.
pub fn largest_component(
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
    let n = mask.len().min(depth.len()).min(queue.len());
    let height = n / width.max(1);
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
            if mask[j] == from && tail < n {
                let zj = depth[j] as f32;
                if (zj - zi).abs() <= jump * zi {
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
