#![no_main]
//! libFuzzer over `fuzz_targets::arena` (see crates/fuzz-targets).
libfuzzer_sys::fuzz_target!(|data: &[u8]| fuzz_targets::arena(data));
