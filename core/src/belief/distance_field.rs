//! A distance field over a belief's grid: for every cell centre, the exact distance to the
//! nearest blocked cell's *box* (not its centre), built with three separable passes. It answers
//! "how far is this point from every obstacle, at least?" in one look-up, which lets the motion
//! checker skip the cell-by-cell test wherever the arm is clearly free and bound how far it may
//! move before it must look again (conservative advancement).
//!
//! The passes work on squared distances in units of a half voxel: a cell `n_a` cells away
//! along axis `a` lies `(n_a − ½)` voxels away from the centre along that axis, so
//! `d² = (v/2)² · Σ_a (2 n_a − 1)²` (a term 0 where `n_a = 0`) — whole numbers, exact in
//! `f32` below 2²⁴ and capped at [`FAR`] (a correct lower bound: 128 voxels or more); the field
//! keeps metres once filled.

use crate::belief::grid::GridSpec;
use crate::geometry::math::Point3;

/// The longest grid side the field handles (cells); a longer grid leaves the field empty.
pub const MAX_SIDE: usize = 512;

/// The largest squared distance kept, in squared half voxels (128 voxels).
pub const FAR: f32 = 65_536.0;

/// `(2n − 1)²` for an offset of `n ≥ 1` cells, 0 for none, capped.
fn axis_term(n: usize) -> f32 {
    if n == 0 {
        0.0
    } else {
        let s = (2 * n - 1) as f32;
        (s * s).min(FAR)
    }
}

/// The grid's geometry as the look-ups need it.
#[derive(Clone, Copy, Debug)]
struct Geometry {
    min: [f32; 3],
    max: [f32; 3],
    voxel: f32,
    inv_voxel: f32,
    dims: [usize; 3],
}

/// The distance field of a set of blocked cells on a grid of at most `N` cells.
#[derive(Clone, Debug)]
pub struct DistanceField<const N: usize> {
    d: [f32; N],
    geo: Option<Geometry>,
}

impl<const N: usize> DistanceField<N> {
    /// An empty field (every look-up answers 0: "could be touching").
    pub const fn new() -> Self {
        Self {
            d: [0.0; N],
            geo: None,
        }
    }

    /// Whether the field holds distances (a grid too large leaves it empty).
    pub fn is_filled(&self) -> bool {
        self.geo.is_some()
    }

    /// Fills the field for the cells of `grid` that `blocked(index)` says are obstacles. A grid
    /// of more than `N` cells or a side longer than [`MAX_SIDE`] leaves the field empty.
    pub fn fill(&mut self, grid: &GridSpec, blocked: impl Fn(usize) -> bool) {
        self.geo = None;
        let [nx, ny, nz] = grid.dims();
        if grid.cells() > N || nx.max(ny).max(nz) > MAX_SIDE {
            return;
        }
        // Along x: the nearest blocked cell of the row, left or right.
        for k in 0..nz {
            for j in 0..ny {
                let row = grid.index(0, j, k);
                let mut last: Option<usize> = None;
                for i in 0..nx {
                    if blocked(row + i) {
                        last = Some(i);
                    }
                    self.d[row + i] = last.map_or(FAR, |l| axis_term(i - l));
                }
                let mut next: Option<usize> = None;
                for i in (0..nx).rev() {
                    if blocked(row + i) {
                        next = Some(i);
                    }
                    if let Some(n) = next {
                        self.d[row + i] = self.d[row + i].min(axis_term(n - i));
                    }
                }
            }
        }
        // Along y, then z: a min-plus convolution of each column with the axis term.
        let mut column = [0.0f32; MAX_SIDE];
        for k in 0..nz {
            for i in 0..nx {
                let at = |j: usize| grid.index(i, j, k);
                self.relax_column(ny, &at, &mut column);
            }
        }
        for j in 0..ny {
            for i in 0..nx {
                let at = |k: usize| grid.index(i, j, k);
                self.relax_column(nz, &at, &mut column);
            }
        }
        let half = 0.5 * grid.voxel();
        for x in self.d.iter_mut().take(grid.cells()) {
            *x = half * libm::sqrtf(*x);
        }
        let bb = grid.aabb();
        self.geo = Some(Geometry {
            min: [bb.min.x, bb.min.y, bb.min.z],
            max: [bb.max.x, bb.max.y, bb.max.z],
            voxel: grid.voxel(),
            inv_voxel: 1.0 / grid.voxel(),
            dims: [nx, ny, nz],
        });
    }

    /// `out[y] = min_j (in[j] + term(|y − j|))` over one column, scanning outwards from `y`
    /// and stopping once the term alone exceeds the best found.
    fn relax_column(&mut self, len: usize, at: &impl Fn(usize) -> usize, column: &mut [f32]) {
        for (y, c) in column.iter_mut().enumerate().take(len) {
            *c = self.d[at(y)];
        }
        for y in 0..len {
            let mut best = column[y];
            for n in 1..len {
                let t = axis_term(n);
                if t >= best {
                    break;
                }
                if y >= n {
                    best = best.min((column[y - n] + t).min(FAR));
                }
                if y + n < len {
                    best = best.min((column[y + n] + t).min(FAR));
                }
            }
            self.d[at(y)] = best;
        }
    }

    /// The distance (m) from the centre of cell `idx` to the nearest blocked cell's box: 0 in a
    /// blocked cell, at least 128 voxels where the sum saturated or nothing is blocked.
    pub fn at_cell(&self, idx: usize) -> f32 {
        match &self.geo {
            Some(g) if idx < g.dims[0] * g.dims[1] * g.dims[2] => self.d[idx],
            _ => 0.0,
        }
    }

    /// A lower bound of the distance (m) from `p` to every blocked cell (0 for an empty
    /// field). `p` is first moved to the nearest point `p'` of the grid's box; each of the
    /// (up to) eight cell centres round `p'` bounds the distance from there by its field value
    /// less the way to it (distances are 1-Lipschitz), and for every `b` inside the box
    /// `|p − b|² ≥ |p − p'|² + |p' − b|²`.
    pub fn lower_bound(&self, p: &Point3) -> f32 {
        let Some(g) = &self.geo else {
            return 0.0;
        };
        // The two cell centres bracketing the point on each axis (one at the grid's faces),
        // and the point's offsets from them.
        let mut lo = [0usize; 3];
        let mut hi = [0usize; 3];
        let mut off = [[0.0f32; 2]; 3];
        let mut outside2 = 0.0;
        for a in 0..3 {
            let x = p[a].clamp(g.min[a], g.max[a]);
            outside2 += (p[a] - x) * (p[a] - x);
            let last = g.dims[a] - 1;
            // Non-negative once clamped: truncation is the floor.
            let c = ((x - g.min[a]) * g.inv_voxel - 0.5).clamp(0.0, last as f32);
            lo[a] = c as usize;
            hi[a] = (lo[a] + 1).min(last);
            for (s, at) in [lo[a], hi[a]].into_iter().enumerate() {
                let centre = g.min[a] + (at as f32 + 0.5) * g.voxel;
                off[a][s] = (x - centre) * (x - centre);
            }
        }
        let (nx, nxy) = (g.dims[0], g.dims[0] * g.dims[1]);
        let mut best = 0.0f32;
        for corner in 0..8 {
            let (sx, sy, sz) = (corner & 1, (corner >> 1) & 1, corner >> 2);
            let i = [lo[0], hi[0]][sx];
            let j = [lo[1], hi[1]][sy];
            let k = [lo[2], hi[2]][sz];
            let d = self.d[i + nx * j + nxy * k];
            // Only a corner that could beat the best needs its square root.
            if d > best {
                let to = libm::sqrtf(off[0][sx] + off[1][sy] + off[2][sz]);
                best = best.max(d - to);
            }
        }
        // Outside the box: Pythagoras through the projection, which makes an obtuse angle
        // with everything inside.
        if outside2 > 0.0 {
            libm::sqrtf(best * best + outside2)
        } else {
            best
        }
    }
}

impl<const N: usize> Default for DistanceField<N> {
    fn default() -> Self {
        Self::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::distance::gjk_distance;
    use crate::geometry::math::Pose;
    use crate::geometry::primitive::{Primitive, Shape};
    use rand_chacha::rand_core::{RngCore, SeedableRng};

    fn blocked_set(grid: &GridSpec, seed: u64) -> [bool; 1000] {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut b = [false; 1000];
        for x in b.iter_mut().take(grid.cells()) {
            *x = rng.next_u32() % 23 == 0;
        }
        b
    }

    /// The field at every centre equals the brute-force minimum over blocked boxes.
    #[test]
    fn cell_distances_match_brute_force() {
        let grid = GridSpec::new(Point3::new(0.1, -0.2, 0.0), [12, 9, 7], 0.02).unwrap();
        for seed in 0..5 {
            let blocked = blocked_set(&grid, seed);
            let mut f = DistanceField::<1000>::new();
            f.fill(&grid, |i| blocked[i]);
            for idx in 0..grid.cells() {
                let [i, j, k] = grid.coords(idx);
                let c = grid.center(i, j, k);
                let mut best = f32::INFINITY;
                for (b, _) in blocked
                    .iter()
                    .enumerate()
                    .take(grid.cells())
                    .filter(|x| *x.1)
                {
                    let [bi, bj, bk] = grid.coords(b);
                    let bb = grid.cell_box(bi, bj, bk);
                    let mut d2 = 0.0;
                    for a in 0..3 {
                        let e = (bb.min[a] - c[a]).max(c[a] - bb.max[a]).max(0.0);
                        d2 += e * e;
                    }
                    best = best.min(libm::sqrtf(d2));
                }
                let got = f.at_cell(idx);
                if best.is_finite() {
                    assert!((got - best).abs() < 1e-5, "cell {idx}: {got} vs {best}");
                } else {
                    assert!(got >= 128.0 * grid.voxel());
                }
            }
        }
    }

    /// The bound never exceeds the exact distance from a point (inside or outside the grid)
    /// to the nearest blocked cell.
    #[test]
    fn the_point_bound_is_a_lower_bound() {
        let grid = GridSpec::new(Point3::origin(), [10, 10, 10], 0.02).unwrap();
        let blocked = blocked_set(&grid, 9);
        let mut f = DistanceField::<1000>::new();
        f.fill(&grid, |i| blocked[i]);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let mut u = move || rng.next_u32() as f32 / u32::MAX as f32;
        let (mut tight, mut inside_n) = (0, 0);
        for _ in 0..400 {
            let p = Point3::new(u() * 0.3 - 0.05, u() * 0.3 - 0.05, u() * 0.3 - 0.05);
            let ball = Primitive::new(
                Shape::Sphere { radius: 1e-6 },
                Pose::translation(p.x, p.y, p.z),
            );
            let mut exact = f32::INFINITY;
            for idx in (0..grid.cells()).filter(|&i| blocked[i]) {
                let [i, j, k] = grid.coords(idx);
                let c = grid.center(i, j, k);
                let cell = Primitive::new(
                    Shape::Box { size: [0.02; 3] },
                    Pose::translation(c.x, c.y, c.z),
                );
                exact = exact.min(gjk_distance(&ball, &cell).max(0.0));
            }
            let lb = f.lower_bound(&p);
            assert!(lb <= exact + 1e-4, "{p:?}: bound {lb} above {exact}");
            let inside = (0..3).all(|a| (0.0..=0.2).contains(&p[a]));
            inside_n += usize::from(inside);
            tight += usize::from(inside && exact - lb < 0.01);
        }
        // Inside the grid, loose by less than half a voxel mostly (85 % measured), or it would
        // not be worth having.
        assert!(tight * 10 >= inside_n * 8, "{tight} of {inside_n}");
    }

    #[test]
    fn an_oversized_grid_leaves_the_field_empty() {
        let grid = GridSpec::new(Point3::origin(), [20, 20, 20], 0.02).unwrap();
        let mut f = DistanceField::<1000>::new();
        f.fill(&grid, |_| false);
        assert!(!f.is_filled());
        assert_eq!(f.lower_bound(&Point3::new(0.1, 0.1, 0.1)), 0.0);
    }
}
