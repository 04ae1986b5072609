#![no_main]
//! libFuzzer over `fuzz_targets::mission_config` (see crates/fuzz-targets).
libfuzzer_sys::fuzz_target!(|data: &[u8]| fuzz_targets::mission_config(data));
