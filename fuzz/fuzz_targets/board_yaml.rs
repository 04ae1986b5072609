#![no_main]
//! libFuzzer over `fuzz_targets::board_yaml` (see crates/fuzz-targets).
libfuzzer_sys::fuzz_target!(|data: &[u8]| fuzz_targets::board_yaml(data));
