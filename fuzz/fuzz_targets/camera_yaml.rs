#![no_main]
//! libFuzzer over `fuzz_targets::camera_yaml` (see crates/fuzz-targets).
libfuzzer_sys::fuzz_target!(|data: &[u8]| fuzz_targets::camera_yaml(data));
