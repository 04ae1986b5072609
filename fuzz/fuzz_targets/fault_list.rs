#![no_main]
//! libFuzzer over `fuzz_targets::fault_list` (see crates/fuzz-targets).
libfuzzer_sys::fuzz_target!(|data: &[u8]| fuzz_targets::fault_list(data));
