//! Every fuzz target under the stable toolchain's mutation fuzzer: 2,000 inputs each in
//! the test suite, `FUZZ_SECONDS=N` for N seconds each (`scripts/fuzz.sh --stable N`).

use fuzz_targets::TARGETS;

#[test]
fn no_parser_of_outside_data_panics_on_mutated_seeds() {
    for t in &TARGETS {
        let run = tests::fuzz::fuzz(t.name, t.tokens, t.run);
        assert!(run.executions > 0, "{}: nothing ran", t.name);
    }
}

#[test]
fn every_corpus_folder_has_a_target() {
    let mut folders: Vec<String> = std::fs::read_dir(tests::root().join("fuzz/corpus"))
        .expect("fuzz/corpus")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    folders.sort();
    let mut names: Vec<&str> = TARGETS.iter().map(|t| t.name).collect();
    names.sort();
    assert_eq!(folders, names);
}
