#![no_main]
//! libFuzzer over `fuzz_targets::ground_frame` (see crates/fuzz-targets).
libfuzzer_sys::fuzz_target!(|data: &[u8]| fuzz_targets::ground_frame(data));
