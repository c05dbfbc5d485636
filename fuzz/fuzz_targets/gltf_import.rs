#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(
    init: {
        beltrami::fuzz_entry::init();
    },
    |data: &[u8]| {
        beltrami::fuzz_entry::gltf_import(data);
    }
);
