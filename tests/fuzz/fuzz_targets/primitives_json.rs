//! Primitives JSON: refused with a reason or primitives that write back to the same.
#![no_main]
use libfuzzer_sys::fuzz_target;

use gpmp_adapter::formats::primitives_json::{from_json, to_json};

fuzz_target!(|text: &str| {
    if let Ok(prims) = from_json(text) {
        for (p, _) in &prims {
            assert!(
                p.shape.volume().is_finite() && p.shape.volume() > 0.0,
                "{p:?}"
            );
        }
        let again = from_json(&to_json(&prims)).expect("own JSON parses");
        assert_eq!(again.len(), prims.len());
    }
});
