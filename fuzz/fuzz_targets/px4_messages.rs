#![no_main]
//! libFuzzer over `fuzz_targets::px4_messages` (see crates/fuzz-targets).
libfuzzer_sys::fuzz_target!(|data: &[u8]| fuzz_targets::px4_messages(data));
