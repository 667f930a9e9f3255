//! Supporting surfaces: where an object may be put down (3.5.2). The singulation task has one,
//! the grid's floor (the table top); the groceries task (3.8) adds each shelf of a cabinet, a
//! flat rectangle at its own height inside the same grid.
//!
//! A surface is given in cells: a rectangle of columns, the layer its top face is the bottom
//! of, and the first layer above it that is not room for objects (the next board, or the
//! grid's top). Surfaces lie on cell boundaries, as the grid's floor does.

use crate::belief::grid::GridSpec;
use crate::geometry::math::Aabb;
use crate::geometry::object::Object;

/// Most supporting surfaces one scene has.
pub const MAX_SUPPORTS: usize = 4;

/// One flat rectangular supporting surface.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Support {
    /// First column along x.
    pub i0: u16,
    /// First column along y.
    pub j0: u16,
    /// One past the last column along x.
    pub i1: u16,
    /// One past the last column along y.
    pub j1: u16,
    /// The layer just above the surface (its top face is at the bottom of this layer).
    pub k0: u16,
    /// One past the last layer of room above it.
    pub k1: u16,
    /// A column is a place only when the whole room above the surface is free (the floor, as
    /// 3.5.2 states it); otherwise only the object's own height must be (a shelf, whose space
    /// just under the board above stays partly unseen from a camera above it).
    pub whole_height: bool,
}

/// Why a surface was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SupportError {
    /// The rectangle or height is not finite, is empty, or lies outside the grid.
    OutsideGrid,
    /// The surface does not lie on a boundary between layers (within 1 % of a cell).
    OffLayer,
    /// More surfaces than [`MAX_SUPPORTS`].
    TooMany,
}

impl core::fmt::Display for SupportError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            SupportError::OutsideGrid => "the supporting surface is empty or outside the grid",
            SupportError::OffLayer => {
                "the supporting surface does not lie on a boundary between the grid's layers"
            }
            SupportError::TooMany => "more supporting surfaces than the planner holds",
        })
    }
}

impl core::error::Error for SupportError {}

impl Support {
    /// The grid's floor, whole.
    pub fn floor(grid: &GridSpec) -> Self {
        let [nx, ny, nz] = grid.dims();
        Self {
            i0: 0,
            j0: 0,
            i1: nx as u16,
            j1: ny as u16,
            k0: 0,
            k1: nz as u16,
            whole_height: true,
        }
    }

    /// The surface `area` (its x and y extent; z is the surface's height) with room up to
    /// `top` (m, world frame): the columns whose centres it covers. A shelf: only the
    /// object's own height must be free.
    pub fn shelf(grid: &GridSpec, area: &Aabb, top: f32) -> Result<Self, SupportError> {
        let o = grid.origin();
        let v = grid.voxel();
        let [nx, ny, nz] = grid.dims();
        let vals = [
            area.min.x, area.min.y, area.max.x, area.max.y, area.min.z, top,
        ];
        if !vals.iter().all(|x| x.is_finite()) {
            return Err(SupportError::OutsideGrid);
        }
        let col = |x: f32, o: f32| libm::roundf((x - o) / v);
        let (i0, i1) = (col(area.min.x, o.x), col(area.max.x, o.x));
        let (j0, j1) = (col(area.min.y, o.y), col(area.max.y, o.y));
        let kz = (area.min.z - o.z) / v;
        let k0 = libm::roundf(kz);
        if libm::fabsf(kz - k0) > 0.01 {
            return Err(SupportError::OffLayer);
        }
        let k1 = libm::floorf((top - o.z) / v + 0.01).min(nz as f32);
        let inside = i0 >= 0.0
            && j0 >= 0.0
            && k0 >= 0.0
            && i1 <= nx as f32
            && j1 <= ny as f32
            && i0 < i1
            && j0 < j1
            && k0 < k1;
        if !inside {
            return Err(SupportError::OutsideGrid);
        }
        Ok(Self {
            i0: i0 as u16,
            j0: j0 as u16,
            i1: i1 as u16,
            j1: j1 as u16,
            k0: k0 as u16,
            k1: k1 as u16,
            whole_height: false,
        })
    }

    /// Height of the surface (m, world frame).
    pub fn z(&self, grid: &GridSpec) -> f32 {
        grid.origin().z + self.k0 as f32 * grid.voxel()
    }

    /// The surface's rectangle in the world frame (x, y; z its height, min and max alike).
    pub fn area(&self, grid: &GridSpec) -> Aabb {
        let o = grid.origin();
        let v = grid.voxel();
        let z = self.z(grid);
        Aabb::new(
            crate::geometry::math::Point3::new(
                o.x + self.i0 as f32 * v,
                o.y + self.j0 as f32 * v,
                z,
            ),
            crate::geometry::math::Point3::new(
                o.x + self.i1 as f32 * v,
                o.y + self.j1 as f32 * v,
                z,
            ),
        )
    }

    /// Whether column `(i, j)` is part of the surface.
    pub fn covers(&self, i: usize, j: usize) -> bool {
        (self.i0 as usize..self.i1 as usize).contains(&i)
            && (self.j0 as usize..self.j1 as usize).contains(&j)
    }

    /// The layers a placement of `object` must find free, or `None` when it is taller than
    /// the room above the surface.
    pub fn layers_for(&self, grid: &GridSpec, object: &Object) -> Option<(usize, usize)> {
        let bb = object.aabb();
        let cells = libm::ceilf((bb.max.z - bb.min.z) / grid.voxel() - 1e-4).max(1.0) as usize;
        let (k0, k1) = (self.k0 as usize, self.k1 as usize);
        if k0 + cells > k1 {
            return None;
        }
        Some((k0, if self.whole_height { k1 } else { k0 + cells }))
    }

    /// The vertical move that sets `object`'s lowest point on the surface.
    pub fn lift(&self, grid: &GridSpec, object: &Object) -> f32 {
        self.z(grid) - object.aabb().min.z
    }
}

/// The surfaces of a scene, in fixed storage. Empty means the grid's floor alone.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Supports {
    list: [Support; MAX_SUPPORTS],
    len: u8,
}

impl Supports {
    /// No surfaces given: the grid's floor alone.
    pub const fn floor_only() -> Self {
        const NONE: Support = Support {
            i0: 0,
            j0: 0,
            i1: 0,
            j1: 0,
            k0: 0,
            k1: 0,
            whole_height: true,
        };
        Self {
            list: [NONE; MAX_SUPPORTS],
            len: 0,
        }
    }

    /// These surfaces, in this order (at most [`MAX_SUPPORTS`]).
    pub fn from_slice(s: &[Support]) -> Result<Self, SupportError> {
        if s.len() > MAX_SUPPORTS {
            return Err(SupportError::TooMany);
        }
        let mut out = Self::floor_only();
        out.list[..s.len()].copy_from_slice(s);
        out.len = s.len() as u8;
        Ok(out)
    }

    /// How many surfaces there are for `grid` (at least one: the floor).
    pub fn count(&self) -> usize {
        (self.len as usize).max(1)
    }

    /// Surface `i` for `grid`; `i < count()`.
    pub fn get(&self, grid: &GridSpec, i: usize) -> Support {
        if self.len == 0 {
            Support::floor(grid)
        } else {
            self.list[i]
        }
    }
}

impl Default for Supports {
    fn default() -> Self {
        Self::floor_only()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::math::{Point3, Pose};
    use crate::geometry::primitive::{Primitive, Shape};

    fn grid() -> GridSpec {
        GridSpec::new(Point3::origin(), [20, 10, 20], 0.02).unwrap()
    }

    #[test]
    fn a_shelf_takes_the_columns_and_layers_it_covers() {
        let g = grid();
        let area = Aabb::new(Point3::new(0.1, 0.04, 0.2), Point3::new(0.3, 0.2, 0.2));
        let s = Support::shelf(&g, &area, 0.34).unwrap();
        assert_eq!((s.i0, s.i1, s.j0, s.j1, s.k0, s.k1), (5, 15, 2, 10, 10, 17));
        assert!((s.z(&g) - 0.2).abs() < 1e-6);
        assert!(s.covers(5, 2) && !s.covers(15, 2) && !s.covers(4, 5));
        // A can 0.1 m tall needs 5 layers; one 0.16 m tall does not fit under 0.34 m.
        let can = |h: f32| {
            Object::single(Primitive::new(
                Shape::Cylinder {
                    radius: 0.03,
                    height: h,
                },
                Pose::translation(0.05, 0.05, 0.0),
            ))
        };
        assert_eq!(s.layers_for(&g, &can(0.1)), Some((10, 15)));
        assert_eq!(s.layers_for(&g, &can(0.16)), None);
        assert!((s.lift(&g, &can(0.1)) - 0.2).abs() < 1e-6);
        // The floor checks the whole column.
        assert_eq!(Support::floor(&g).layers_for(&g, &can(0.1)), Some((0, 20)));
    }

    #[test]
    fn a_surface_off_the_layers_or_outside_the_grid_is_refused() {
        let g = grid();
        let off = Aabb::new(Point3::new(0.1, 0.04, 0.21), Point3::new(0.3, 0.2, 0.21));
        assert_eq!(Support::shelf(&g, &off, 0.3), Err(SupportError::OffLayer));
        let out = Aabb::new(Point3::new(0.1, 0.04, 0.2), Point3::new(0.5, 0.2, 0.2));
        assert_eq!(
            Support::shelf(&g, &out, 0.3),
            Err(SupportError::OutsideGrid)
        );
        let nan = Aabb::new(Point3::new(f32::NAN, 0.04, 0.2), Point3::new(0.3, 0.2, 0.2));
        assert_eq!(
            Support::shelf(&g, &nan, 0.3),
            Err(SupportError::OutsideGrid)
        );
        let flat = Aabb::new(Point3::new(0.1, 0.04, 0.2), Point3::new(0.3, 0.2, 0.2));
        assert_eq!(
            Support::shelf(&g, &flat, 0.2),
            Err(SupportError::OutsideGrid)
        );
        let five = [Support::floor(&g); 5];
        assert_eq!(Supports::from_slice(&five), Err(SupportError::TooMany));
        let none = Supports::default();
        assert_eq!(none.count(), 1);
        assert_eq!(none.get(&g, 0), Support::floor(&g));
    }
}
