//! The planner's and the motion planner's working memory and the object set are built in
//! `const` context, at the capacities of a large scene: a firmware places them in `static`s,
//! neither on its stack nor on a heap. Here they are read from `static`s in place (a
//! firmware's would sit behind a lock or a single owner).

use gpmp_core::capacity::{CELLS, RAYS};
use gpmp_core::geometry::object::ObjectSet;
use gpmp_core::motion::pickplace::PlanScratch;
use gpmp_core::plan::select::Scratch;

/// The motion planner's trees, as the adapter sizes them.
const TREE: usize = 4096;

static PLANNER: Scratch<CELLS, RAYS> = Scratch::new();
static MOTION: PlanScratch<CELLS, TREE> = PlanScratch::new();
static KNOWN: ObjectSet = ObjectSet::new();

#[test]
fn working_memory_is_built_at_compile_time() {
    assert_eq!(PLANNER.rays_retraced(), 0);
    assert!(KNOWN.is_empty());
    let sizes = (
        core::mem::size_of_val(&PLANNER),
        core::mem::size_of_val(&MOTION),
    );
    println!(
        "in statics: planner scratch {} B, motion scratch {} B",
        sizes.0, sizes.1
    );
    assert!(sizes.0 > CELLS && sizes.1 > CELLS);
}
