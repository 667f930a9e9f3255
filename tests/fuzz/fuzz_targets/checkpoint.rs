//! Checkpoint files (`state.json`): refused with the reason or a state and belief that agree —
//! checked against this repository's robot and, so that the checks past that one are reached,
//! against what the input itself says it was computed for.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use gpmp_adapter::formats::checkpoint::{Checkpoint, ComputedFor, State};
use gpmp_adapter::formats::config::Setup;

fn setup() -> &'static Setup {
    static SETUP: OnceLock<Setup> = OnceLock::new();
    SETUP.get_or_init(|| {
        let robot = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../adapter/robot.toml");
        Setup::read(&robot).expect("the repository's robot.toml")
    })
}

fn check(cp: &Checkpoint, data: &[u8]) {
    let path = PathBuf::from("state.json");
    if let Ok((state, belief)) = cp.decode(data, &path) {
        assert_eq!(*belief.grid(), state.grid);
        assert!(belief.occluded_count() as usize <= state.grid.cells());
        assert!(!state.frame_file.contains('/'));
    }
}

fuzz_target!(|data: &[u8]| {
    let s = setup();
    let dir = Path::new("/nonexistent-gpmp-fuzz");
    let axes: Vec<_> = s.axes.iter().map(|a| a.limit).collect();
    check(&Checkpoint::at(dir, ComputedFor::of(s), axes.clone()), data);
    if let Ok(state) = serde_json::from_slice::<State>(data) {
        check(&Checkpoint::at(dir, state.computed_for, axes), data);
    }
});
