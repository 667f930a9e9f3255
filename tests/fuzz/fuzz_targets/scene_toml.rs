//! Scene TOML files: refused with a reason or a scene that writes back to one that reads.
#![no_main]
use libfuzzer_sys::fuzz_target;

use gpmp_hil::world::scene::Scene;

fuzz_target!(|text: &str| {
    if let Ok(s) = Scene::from_toml(text) {
        let again = s.to_toml().expect("a scene writes");
        let back = Scene::from_toml(&again).expect("own TOML reads");
        assert_eq!(back.objects.len(), s.objects.len());
    }
});
