//! The voxel grid's geometry: an axis-aligned block of cubic cells in the world frame, x fastest,
//! and the exact traversal of a ray through it (Amanatides & Woo 1987).

use crate::geometry::math::{Aabb, Point3, Vec3};
use crate::geometry::ray::{ray_aabb, Ray};

/// Where the grid sits and how it is divided. The bottom face is the supporting surface.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(try_from = "GridFields")
)]
pub struct GridSpec {
    origin: Point3,
    dims: [u16; 3],
    voxel: f32,
}

/// A grid's stored fields, checked by [`GridSpec::new`].
#[cfg(feature = "serde")]
#[derive(serde::Deserialize)]
struct GridFields {
    origin: Point3,
    dims: [u16; 3],
    voxel: f32,
}

#[cfg(feature = "serde")]
impl TryFrom<GridFields> for GridSpec {
    type Error = GridError;
    fn try_from(f: GridFields) -> Result<Self, GridError> {
        GridSpec::new(f.origin, f.dims, f.voxel)
    }
}

/// The most cells a grid may have: its cell indices then fit 32 bits, so that counting them
/// cannot overflow on a 32-bit target (a microcontroller's `usize`).
pub const MAX_GRID_CELLS: u64 = u32::MAX as u64;

/// Why a grid was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GridError {
    /// Voxel edge not a finite positive length.
    BadVoxel,
    /// A dimension is zero.
    ZeroCells,
    /// The origin is not finite.
    BadOrigin,
    /// More cells than [`MAX_GRID_CELLS`].
    TooLarge,
    /// More cells than the storage holds.
    TooManyCells {
        /// Cells the grid needs.
        cells: usize,
        /// Cells the storage holds.
        capacity: usize,
    },
}

impl core::fmt::Display for GridError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            GridError::BadVoxel => write!(f, "voxel size must be a finite positive length"),
            GridError::ZeroCells => write!(f, "the grid has zero voxels along some axis"),
            GridError::BadOrigin => write!(f, "the grid origin is not finite"),
            GridError::TooLarge => write!(f, "the grid has more than {MAX_GRID_CELLS} voxels"),
            GridError::TooManyCells { cells, capacity } => {
                write!(
                    f,
                    "the grid needs {cells} voxels but the belief holds at most {capacity}"
                )
            }
        }
    }
}

impl core::error::Error for GridError {}

impl GridSpec {
    /// A grid with its lower corner at `origin`, `dims` cells per axis of edge `voxel`; at
    /// most [`MAX_GRID_CELLS`] cells.
    pub fn new(origin: Point3, dims: [u16; 3], voxel: f32) -> Result<Self, GridError> {
        if !(voxel.is_finite() && voxel > 0.0) {
            return Err(GridError::BadVoxel);
        }
        if dims.contains(&0) {
            return Err(GridError::ZeroCells);
        }
        if !origin.iter().all(|c| c.is_finite()) {
            return Err(GridError::BadOrigin);
        }
        if dims.iter().map(|&d| d as u64).product::<u64>() > MAX_GRID_CELLS {
            return Err(GridError::TooLarge);
        }
        Ok(Self {
            origin,
            dims,
            voxel,
        })
    }

    /// The grid covering the box `[origin, origin + size]` with cells of edge `voxel`
    /// (sizes rounded to the nearest whole number of cells).
    pub fn covering(origin: Point3, size: Vec3, voxel: f32) -> Result<Self, GridError> {
        if !(voxel.is_finite() && voxel > 0.0) {
            return Err(GridError::BadVoxel);
        }
        let mut dims = [0u16; 3];
        for i in 0..3 {
            let n = libm::roundf(size[i] / voxel);
            if !(n.is_finite() && n >= 1.0 && n <= u16::MAX as f32) {
                return Err(GridError::ZeroCells);
            }
            dims[i] = n as u16;
        }
        Self::new(origin, dims, voxel)
    }

    /// Lower corner.
    pub fn origin(&self) -> Point3 {
        self.origin
    }
    /// Cells per axis.
    pub fn dims(&self) -> [usize; 3] {
        [
            self.dims[0] as usize,
            self.dims[1] as usize,
            self.dims[2] as usize,
        ]
    }
    /// Cell edge (m).
    pub fn voxel(&self) -> f32 {
        self.voxel
    }
    /// Total cells.
    pub fn cells(&self) -> usize {
        let [x, y, z] = self.dims();
        x * y * z
    }
    /// Number of columns (cells of one z layer).
    pub fn columns(&self) -> usize {
        let [x, y, _] = self.dims();
        x * y
    }
    /// Volume of one cell (m³).
    pub fn cell_volume(&self) -> f32 {
        self.voxel * self.voxel * self.voxel
    }

    /// Linear index of cell `(i, j, k)`, x fastest.
    pub fn index(&self, i: usize, j: usize, k: usize) -> usize {
        let [x, y, _] = self.dims();
        i + x * (j + y * k)
    }

    /// Cell coordinates of a linear index.
    pub fn coords(&self, idx: usize) -> [usize; 3] {
        let [x, y, _] = self.dims();
        [idx % x, (idx / x) % y, idx / (x * y)]
    }

    /// Centre of cell `(i, j, k)`.
    pub fn center(&self, i: usize, j: usize, k: usize) -> Point3 {
        let v = self.voxel;
        self.origin
            + Vec3::new(
                (i as f32 + 0.5) * v,
                (j as f32 + 0.5) * v,
                (k as f32 + 0.5) * v,
            )
    }

    /// The cell holding world point `p`, if it is inside the grid.
    pub fn cell_of(&self, p: &Point3) -> Option<usize> {
        let dims = self.dims();
        let mut c = [0usize; 3];
        for a in 0..3 {
            let f = libm::floorf((p[a] - self.origin[a]) / self.voxel);
            if !(f >= 0.0 && f < dims[a] as f32) {
                return None;
            }
            c[a] = f as usize;
        }
        Some(self.index(c[0], c[1], c[2]))
    }

    /// The world box of cell `(i, j, k)`.
    pub fn cell_box(&self, i: usize, j: usize, k: usize) -> Aabb {
        let v = self.voxel;
        let lo = self.origin + Vec3::new(i as f32 * v, j as f32 * v, k as f32 * v);
        Aabb::new(lo, lo + Vec3::repeat(v))
    }

    /// The whole grid's box.
    pub fn aabb(&self) -> Aabb {
        let [x, y, z] = self.dims();
        let v = self.voxel;
        Aabb::new(
            self.origin,
            self.origin + Vec3::new(x as f32 * v, y as f32 * v, z as f32 * v),
        )
    }

    /// The range of cells `[lo, hi)` per axis that overlap a world box (empty where it misses).
    pub fn cell_range(&self, b: &Aabb) -> [(usize, usize); 3] {
        let dims = self.dims();
        let mut r = [(0, 0); 3];
        for a in 0..3 {
            let lo = libm::floorf((b.min[a] - self.origin[a]) / self.voxel);
            let hi = libm::floorf((b.max[a] - self.origin[a]) / self.voxel) + 1.0;
            let lo = lo.clamp(0.0, dims[a] as f32) as usize;
            let hi = hi.clamp(0.0, dims[a] as f32) as usize;
            r[a] = (lo, hi.max(lo));
        }
        r
    }

    /// Walks the cells `ray` crosses, in order, calling `visit(cell, t_exit)` with the distance
    /// at which the ray leaves each cell; `visit` returns `false` to stop. Every cell the ray's
    /// line passes through inside the grid is visited once; the walk is bounded by the grid's
    /// size whatever the input.
    pub fn traverse(&self, ray: &Ray, mut visit: impl FnMut(usize, f32) -> bool) {
        let Some((t_in, t_out)) = ray_aabb(ray, &self.aabb()) else {
            return;
        };
        if t_out < 0.0 {
            return;
        }
        let t_in = t_in.max(0.0);
        let dims = self.dims();
        let p = ray.at(t_in);
        let mut cell = [0usize; 3];
        let mut step = [0isize; 3];
        for a in 0..3 {
            let c = libm::floorf((p[a] - self.origin[a]) / self.voxel);
            cell[a] = c.clamp(0.0, (dims[a] - 1) as f32) as usize;
            step[a] = if ray.dir[a] > 0.0 {
                1
            } else if ray.dir[a] < 0.0 {
                -1
            } else {
                0
            };
        }
        let boundary_t = |a: usize, c: usize| -> f32 {
            match step[a] {
                0 => f32::INFINITY,
                s => {
                    let edge = if s > 0 { c + 1 } else { c };
                    (self.origin[a] + edge as f32 * self.voxel - ray.origin[a]) / ray.dir[a]
                }
            }
        };
        // Amanatides & Woo (1987): where the ray leaves the current cell through each axis's
        // face, advanced by one cell's crossing time along the axis it steps along.
        let mut bt = [0, 1, 2].map(|a| boundary_t(a, cell[a]));
        let delta = [0, 1, 2].map(|a| match step[a] {
            0 => f32::INFINITY,
            _ => self.voxel / ray.dir[a].abs(),
        });
        let max_steps = dims[0] + dims[1] + dims[2] + 3;
        for _ in 0..max_steps {
            let [tx, ty, tz] = bt;
            let (axis, t_next) = if tx <= ty && tx <= tz {
                (0, tx)
            } else if ty <= tz {
                (1, ty)
            } else {
                (2, tz)
            };
            let t_exit = t_next.min(t_out);
            if !visit(self.index(cell[0], cell[1], cell[2]), t_exit) || t_next >= t_out {
                return;
            }
            let next = cell[axis] as isize + step[axis];
            if next < 0 || next >= dims[axis] as isize {
                return;
            }
            cell[axis] = next as usize;
            bt[axis] += delta[axis];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A grid whose cell count a 32-bit `usize` could not hold is refused, not wrapped to a
    /// small count that passes the capacity checks (4096 × 4096 × 256 = 2³²).
    #[test]
    fn a_grid_of_more_cells_than_32_bits_count_is_refused() {
        let o = Point3::origin();
        assert_eq!(
            GridSpec::new(o, [4096, 4096, 256], 0.01),
            Err(GridError::TooLarge)
        );
        assert_eq!(
            GridSpec::new(o, [u16::MAX, u16::MAX, 1], 0.01).map(|g| g.cells()),
            Ok(u16::MAX as usize * u16::MAX as usize)
        );
    }

    #[test]
    fn the_cell_of_a_point_is_the_cell_whose_box_holds_it() {
        use rand_chacha::rand_core::{RngCore, SeedableRng};
        let g = GridSpec::new(Point3::new(0.1, -0.2, 0.0), [7, 5, 6], 0.05).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(12);
        let mut u = move || rng.next_u32() as f32 / u32::MAX as f32;
        let mut inside = 0;
        for _ in 0..2000 {
            let p = Point3::new(u() * 0.6 - 0.05, u() * 0.4 - 0.3, u() * 0.4 - 0.05);
            let holder = (0..g.cells()).find(|&c| {
                let [i, j, k] = g.coords(c);
                let b = g.cell_box(i, j, k);
                (0..3).all(|a| p[a] >= b.min[a] && p[a] < b.max[a])
            });
            // Points within float error of a face may go either way.
            let on_face = (0..3).any(|a| {
                let f = (p[a] - g.origin()[a]) / g.voxel();
                (f - libm::roundf(f)).abs() < 1e-4
            });
            if !on_face {
                assert_eq!(g.cell_of(&p), holder, "{p:?}");
            }
            inside += usize::from(holder.is_some());
        }
        assert!(inside > 500);
        assert_eq!(g.cell_of(&Point3::new(f32::NAN, 0.0, 0.0)), None);
    }

    /// The walk of [`GridSpec::traverse`] written plainly: every face's crossing distance
    /// computed from the cell at each step.
    fn traverse_reference(g: &GridSpec, ray: &Ray, out: &mut heapless::Vec<(usize, f32), 128>) {
        let Some((t_in, t_out)) = ray_aabb(ray, &g.aabb()) else {
            return;
        };
        if t_out < 0.0 {
            return;
        }
        let dims = g.dims();
        let p = ray.at(t_in.max(0.0));
        let mut cell = [0usize; 3];
        for a in 0..3 {
            let c = libm::floorf((p[a] - g.origin()[a]) / g.voxel());
            cell[a] = c.clamp(0.0, (dims[a] - 1) as f32) as usize;
        }
        let face = |a: usize, c: usize| -> f32 {
            let d = ray.dir[a];
            if d == 0.0 {
                return f32::INFINITY;
            }
            let edge = if d > 0.0 { c + 1 } else { c };
            (g.origin()[a] + edge as f32 * g.voxel() - ray.origin[a]) / d
        };
        loop {
            let t = [0, 1, 2].map(|a| face(a, cell[a]));
            let a = if t[0] <= t[1] && t[0] <= t[2] {
                0
            } else if t[1] <= t[2] {
                1
            } else {
                2
            };
            out.push((g.index(cell[0], cell[1], cell[2]), t[a].min(t_out)))
                .unwrap();
            let next = cell[a] as isize + if ray.dir[a] > 0.0 { 1 } else { -1 };
            if t[a] >= t_out || next < 0 || next >= dims[a] as isize {
                return;
            }
            cell[a] = next as usize;
        }
    }

    #[test]
    fn traversal_walks_the_cells_of_the_plain_walk() {
        use rand_chacha::rand_core::{RngCore, SeedableRng};
        let g = GridSpec::new(Point3::new(0.1, -0.4, 0.0), [40, 32, 25], 0.02).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut u = move || rng.next_u32() as f32 / u32::MAX as f32;
        let mut fast = heapless::Vec::<(usize, f32), 128>::new();
        let mut plain = heapless::Vec::<(usize, f32), 128>::new();
        for _ in 0..5000 {
            let o = Point3::new(u() * 2.0 - 0.5, u() * 2.0 - 1.4, u() * 1.5 - 0.2);
            let ray = Ray::new(o, Vec3::new(u() - 0.5, u() - 0.5, u() - 0.5));
            fast.clear();
            plain.clear();
            g.traverse(&ray, |c, t| {
                fast.push((c, t)).unwrap();
                true
            });
            traverse_reference(&g, &ray, &mut plain);
            assert_eq!(fast.len(), plain.len(), "{ray:?}");
            for (a, b) in fast.iter().zip(&plain) {
                assert_eq!(a.0, b.0, "{ray:?}");
                assert!(
                    (a.1 - b.1).abs() <= 1e-5 * b.1.abs().max(1.0),
                    "{a:?} vs {b:?}"
                );
            }
        }
    }

    #[test]
    fn traversal_visits_the_cells_a_sampled_line_passes() {
        use rand_chacha::rand_core::{RngCore, SeedableRng};
        let g = GridSpec::new(Point3::new(0.1, -0.2, 0.0), [7, 5, 6], 0.05).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let mut u = move || rng.next_u32() as f32 / u32::MAX as f32;
        for _ in 0..500 {
            let o = Point3::new(u() * 1.2 - 0.3, u() * 1.2 - 0.8, u() * 1.0 - 0.3);
            let ray = Ray::new(o, Vec3::new(u() - 0.5, u() - 0.5, u() - 0.5));
            let mut seen = [false; 7 * 5 * 6];
            let mut last_t = 0.0f32;
            let mut count = 0;
            g.traverse(&ray, |c, t| {
                assert!(!seen[c], "cell visited twice");
                assert!(t >= last_t - 1e-6, "exits out of order");
                seen[c] = true;
                last_t = t;
                count += 1;
                true
            });
            // Dense samples along the ray fall only in visited cells (away from cell faces).
            for s in 0..4000 {
                let q = ray.at(s as f32 * 0.0005);
                let rel = (q - g.origin()) / g.voxel();
                let near_face = (0..3).any(|a| (rel[a] - libm::roundf(rel[a])).abs() < 1e-3);
                let inside = (0..3).all(|a| rel[a] >= 0.0 && (rel[a] as usize) < g.dims()[a]);
                if inside && !near_face {
                    let c = g.index(rel[0] as usize, rel[1] as usize, rel[2] as usize);
                    assert!(seen[c], "sample in an unvisited cell");
                }
            }
            assert!(count <= 7 + 5 + 6 + 3);
        }
    }

    #[test]
    fn refuses_bad_grids() {
        assert_eq!(
            GridSpec::new(Point3::origin(), [1, 1, 1], 0.0),
            Err(GridError::BadVoxel)
        );
        assert_eq!(
            GridSpec::new(Point3::origin(), [1, 0, 1], 0.1),
            Err(GridError::ZeroCells)
        );
        assert_eq!(
            GridSpec::new(Point3::new(f32::NAN, 0.0, 0.0), [1, 1, 1], 0.1),
            Err(GridError::BadOrigin)
        );
        assert_eq!(
            GridSpec::covering(Point3::origin(), Vec3::new(1.0, 0.5, 0.5), 0.02)
                .unwrap()
                .dims(),
            [50, 25, 25]
        );
    }
}
