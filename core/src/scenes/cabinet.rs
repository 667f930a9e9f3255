//! The put-away-groceries scene (3.8, Fig. 3.7) as data: a counter table holding groceries and,
//! beside it, a cabinet of three shelves — one per food type, each at its own height — all in
//! one voxel grid; the groceries, the camera, and the random scenes of the experiment. Shared
//! by the experiment (in `gpmp-hil`) and core's benchmark, so both measure the same scenes.
//!
//! The grid is 1.0 × 0.4 × 0.6 m of 2 cm cells (50 × 20 × 30), its floor the table top
//! (z = 0). The table is x ∈ [0, 0.5); the cabinet x ∈ [0.54, 1.0), y ∈ [0.04, 0.32), open
//! towards the camera (−y): the can shelf on its floor at z = 0, boards of 2 cm whose tops are
//! the box shelf (z = 0.2) and the fruit shelf (z = 0.4). The boards are one fixture; the
//! cabinet has no walls. The camera stands 1 m in front of the grid at 0.42 m, about the
//! fruit shelf's height, as a robot's head camera faces a cabinet: from higher up the boards
//! hide the upper back of each shelf below them (from the study's camera, 0.8 m up, a soup can
//! found no room on the can shelf); from here it looks into every shelf, and the groceries on
//! the table hide much of it behind them.

use crate::belief::camera::Camera;
use crate::belief::grid::GridSpec;
use crate::geometry::math::{Aabb, Point3, Pose};
use crate::geometry::object::{Object, MAX_PARTS};
use crate::geometry::primitive::{Primitive, Shape};
use crate::plan::support::{Support, Supports};
use crate::scenes::tabletop::{scatter_upright, SceneError, VOXEL};
use crate::task::groceries::{food_of_shape, Food, Groceries};

/// Most groceries a scene holds (the experiment's scenes hold 6–9).
pub const MAX_GROCERIES: usize = 9;
/// The experiment's grocery counts.
pub const GROCERY_COUNTS: [usize; 4] = [6, 7, 8, 9];

/// The table's extent in x (m).
pub const TABLE_X: f32 = 0.5;
/// The cabinet's extent: x from, x to, y from, y to (m).
pub const CABINET: [f32; 4] = [0.54, 1.0, 0.04, 0.32];
/// Heights of the shelves' surfaces (m), fruit, box and can shelf (the order of [`Food::ALL`]).
pub const SHELF_Z: [f32; 3] = [0.4, 0.2, 0.0];
/// Board thickness (m).
pub const BOARD: f32 = 0.02;

/// The groceries, YCB-like, upright, sized for their shelves: (name, shape).
pub const CATALOGUE: [(&str, Shape); 13] = [
    ("apple", Shape::Sphere { radius: 0.036 }),
    ("orange", Shape::Sphere { radius: 0.038 }),
    ("lemon", Shape::Sphere { radius: 0.028 }),
    ("peach", Shape::Sphere { radius: 0.031 }),
    ("plum", Shape::Sphere { radius: 0.025 }),
    (
        "gelatin box",
        Shape::Box {
            size: [0.085, 0.028, 0.073],
        },
    ),
    (
        "pudding box",
        Shape::Box {
            size: [0.11, 0.035, 0.089],
        },
    ),
    (
        "tea box",
        Shape::Box {
            size: [0.12, 0.065, 0.07],
        },
    ),
    (
        "soup can",
        Shape::Cylinder {
            radius: 0.033,
            height: 0.101,
        },
    ),
    (
        "tuna can",
        Shape::Cylinder {
            radius: 0.043,
            height: 0.033,
        },
    ),
    (
        "tomato can",
        Shape::Cylinder {
            radius: 0.037,
            height: 0.11,
        },
    ),
    (
        "bean can",
        Shape::Cylinder {
            radius: 0.038,
            height: 0.115,
        },
    ),
    (
        "cereal bar box",
        Shape::Box {
            size: [0.14, 0.05, 0.06],
        },
    ),
];

/// The grid over table and cabinet.
pub fn grid() -> GridSpec {
    GridSpec::new(Point3::origin(), [50, 20, 30], VOXEL).unwrap_or_else(|_| unreachable!())
}

/// The camera of the groceries scene (module notes): at (0.5, −1, 0.42) m, looking at
/// (0.5, 0.2, 0.2) m — 10° down; every cell of the empty table is crossed by its rays.
pub fn camera() -> Camera {
    let eye = Point3::new(0.5, -1.0, 0.42);
    let target = Point3::new(0.5, 0.2, 0.2);
    Camera {
        intrinsics: crate::scenes::tabletop::intrinsics(),
        pose: Camera::look_at(eye, target, crate::geometry::math::Vec3::z())
            .unwrap_or_else(Pose::identity),
    }
}

/// The table as a supporting surface (the grid's floor over x < [`TABLE_X`]).
pub fn table() -> Support {
    let g = grid();
    let mut t = Support::floor(&g);
    t.i1 = libm::roundf(TABLE_X / VOXEL) as u16;
    t
}

/// Each food type's shelf, in [`Food::ALL`] order.
pub fn shelves() -> [Support; 3] {
    let g = grid();
    let top = g.aabb().max.z;
    core::array::from_fn(|s| {
        let z = SHELF_Z[s];
        // The room above a shelf ends at the board over it (the next higher shelf's surface
        // less a board) or at the grid's top.
        let over = SHELF_Z
            .iter()
            .filter(|&&h| h > z + 1e-4)
            .fold(top + BOARD, |a, &h| a.min(h))
            - BOARD;
        let area = Aabb::new(
            Point3::new(CABINET[0], CABINET[2], z),
            Point3::new(CABINET[1], CABINET[3], z),
        );
        Support::shelf(&g, &area, over).unwrap_or_else(|_| unreachable!())
    })
}

/// The table and the shelves, as the planner's surfaces (table first, then [`shelves`]).
pub fn supports() -> Supports {
    let s = shelves();
    Supports::from_slice(&[table(), s[0], s[1], s[2]]).unwrap_or_else(|_| unreachable!())
}

/// The cabinet's boards (under the box and the fruit shelf) as one fixture.
pub fn cabinet() -> Object {
    let (x0, x1, y0, y1) = (CABINET[0], CABINET[1], CABINET[2], CABINET[3]);
    let centre = Point3::new(0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.0);
    let mut boards = heapless::Vec::<Primitive, MAX_PARTS>::new();
    for &z in SHELF_Z.iter().filter(|&&z| z > 0.0) {
        let b = Primitive::new(
            Shape::Box {
                size: [x1 - x0, y1 - y0, BOARD],
            },
            Pose::translation(0.0, 0.0, z - 0.5 * BOARD),
        );
        // The cabinet's boards are fewer than the fixture's part capacity.
        let _ = boards.push(b);
    }
    Object::fixture(Pose::translation(centre.x, centre.y, centre.z), &boards)
        .unwrap_or_else(|_| unreachable!())
}

/// The task for the scene with its default weights: α = 0.01 and β = 0.002 per voxel
/// (revealing 100 hidden cells of the table is worth as much as a grocery put away; hiding
/// 500 shelf cells from view as much as one), V_max_unknown = 5. `unobservable`: the cells no
/// camera ray reaches with the cabinet alone ([`crate::belief::Belief::init`] with
/// [`cabinet`] as the only object).
pub fn task(unobservable: u32) -> Groceries {
    Groceries {
        grid: grid(),
        shelves: shelves(),
        alpha: 0.01,
        beta: 0.002,
        v_max_unknown: 5,
        unobservable,
    }
}

/// Scenes in the experiment (5 of each count in [`GROCERY_COUNTS`]).
pub const STUDY_SCENES: usize = 20;

/// The experiment's scene `index` for `seed`: how many groceries it holds
/// (`GROCERY_COUNTS[index mod 4]`) and the seed of the generator its [`random_groceries`] draw
/// from — a function of (seed, index) alone, like [`crate::scenes::tabletop::scene_seed`].
pub fn study_scene(index: usize, seed: u64) -> (usize, u64) {
    let n = GROCERY_COUNTS[index % GROCERY_COUNTS.len()];
    let s = seed ^ 0x6772_6f63_6572_7900 ^ (index as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    (n, s)
}

/// A generated scene's groceries: name and primitive.
pub type Groceries9 = heapless::Vec<(&'static str, Primitive), MAX_GROCERIES>;

/// `n` groceries (1–9) standing upright on the table at uniform random positions, boxes at a
/// uniform random yaw, none within [`crate::scenes::tabletop::MIN_GAP`] of another: as even a mix of the three food
/// types as `n` allows (a shelf takes at most three), each a uniform draw from its type in
/// [`CATALOGUE`]. Bounded: 500 tries per grocery, 200 restarts.
pub fn random_groceries<R: rand_core::RngCore>(
    n: usize,
    rng: &mut R,
) -> Result<Groceries9, SceneError> {
    if n == 0 || n > MAX_GROCERIES {
        return Err(SceneError::BadCount);
    }
    let t = table();
    // Inside the table with a cell to spare at its edges.
    let area = Aabb::new(
        Point3::new(VOXEL, VOXEL, 0.0),
        Point3::new(
            t.i1 as f32 * VOXEL - VOXEL,
            t.j1 as f32 * VOXEL - VOXEL,
            0.0,
        ),
    );
    let first = (rng.next_u32() % 3) as usize;
    let item = |g: usize, rng: &mut R| {
        let food = Food::ALL[(first + g) % 3];
        let kinds: heapless::Vec<usize, 16> = (0..CATALOGUE.len())
            .filter(|&c| food_of_shape(&CATALOGUE[c].1) == food)
            .collect();
        CATALOGUE[kinds[(rng.next_u32() as usize) % kinds.len()]]
    };
    scatter_upright(n, item, &area, rng)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::belief::Belief;
    use crate::geometry::object::ObjectSet;
    use crate::task::groceries::food_of;

    #[test]
    fn the_shelves_sit_in_the_cabinet_one_per_food_at_its_own_height() {
        let g = grid();
        let s = shelves();
        let zs: [f32; 3] = core::array::from_fn(|i| s[i].z(&g));
        assert!((zs[0] - 0.4).abs() < 1e-5 && (zs[1] - 0.2).abs() < 1e-5 && zs[2].abs() < 1e-5);
        // Room: under the board above, or up to the grid's top.
        assert_eq!((s[2].k0, s[2].k1), (0, 9));
        assert_eq!((s[1].k0, s[1].k1), (10, 19));
        assert_eq!((s[0].k0, s[0].k1), (20, 30));
        for sh in &s {
            assert_eq!((sh.i0, sh.i1, sh.j0, sh.j1), (27, 50, 2, 16));
        }
        assert_eq!((table().i0, table().i1), (0, 25));
        // Every grocery fits under the board over its shelf.
        for (name, shape) in CATALOGUE {
            let o = Object::single(Primitive::new(shape, Pose::identity()));
            let f = food_of(&o).unwrap();
            assert!(s[f.index()].layers_for(&g, &o).is_some(), "{name}");
        }
        // The boards are cells of the fixture: the board under the fruit shelf is layer 19.
        let mut b = Belief::<30_000>::unseen(g).unwrap();
        b.stamp(0, &cabinet());
        assert!(crate::belief::label_object(b.label(g.index(30, 5, 19))) == Some(0));
        assert!(crate::belief::label_object(b.label(g.index(30, 5, 9))) == Some(0));
        assert!(crate::belief::label_object(b.label(g.index(30, 5, 10))).is_none());
        // The camera crosses every cell of the empty table.
        let mut e = Belief::<30_000>::unseen(g).unwrap();
        e.observe(&camera(), &ObjectSet::new());
        let t = table();
        let hidden = (0..g.cells())
            .filter(|&c| {
                let [i, j, _] = g.coords(c);
                t.covers(i, j) && e.label(c) == crate::belief::OCCLUDED
            })
            .count();
        assert_eq!(hidden, 0);
    }

    #[test]
    fn random_scenes_are_balanced_inside_the_table_and_apart() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        use rand_core::SeedableRng;
        for n in GROCERY_COUNTS {
            let gs = random_groceries(n, &mut rng).unwrap();
            assert_eq!(gs.len(), n);
            let mut per = [0; 3];
            let mut set = ObjectSet::new();
            for (_, p) in &gs {
                let o = Object::single(*p);
                per[food_of(&o).unwrap().index()] += 1;
                let bb = o.aabb();
                assert!(bb.min.x > 0.0 && bb.max.x < TABLE_X && bb.min.y > 0.0 && bb.max.y < 0.4);
                assert!(bb.min.z.abs() < 1e-4, "resting on the table");
                set.push(o).unwrap();
            }
            assert!(per.iter().all(|&c| c <= 3 && c + 1 >= n / 3), "{per:?}");
        }
        assert_eq!(random_groceries(10, &mut rng), Err(SceneError::BadCount));
    }
}
