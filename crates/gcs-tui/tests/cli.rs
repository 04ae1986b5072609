//! `gcs-tui` has a real `--help` and explains bad arguments and a missing terminal in one
//! line, without a panic.

use tests::run;

const GCS: &str = env!("CARGO_BIN_EXE_gcs-tui");

#[test]
fn help_names_the_connection_the_key_and_the_abort_key() {
    let (code, out, _) = run(GCS, &["--help"]);
    assert_eq!(code, 0);
    for w in ["--connect", "--key", "abort"] {
        assert!(out.contains(w), "gcs-tui --help mentions {w}:\n{out}");
    }
}

#[test]
fn a_missing_key_names_the_file() {
    let (code, _, err) = run(GCS, &["--key", "/nonexistent/ground.key"]);
    assert_eq!(code, 1);
    assert!(err.contains("cannot read key file /nonexistent/ground.key"), "{err}");
}

#[test]
fn a_missing_key_points_at_the_way_out() {
    let (_, _, err) = run(GCS, &["--key", "/nonexistent/ground.key"]);
    assert!(err.contains("--insecure"), "{err}");
}

#[test]
fn a_bad_address_says_what_is_expected() {
    let (code, _, err) = run(GCS, &["--insecure", "--connect", "tcp:1.2.3.4:5"]);
    assert_eq!(code, 1);
    assert!(err.contains("expected udp:HOST:PORT"), "{err}");
}

#[test]
fn no_terminal_is_a_clear_error_not_a_panic() {
    // Under `cargo test` stdin is no terminal.
    let (code, _, err) = run(GCS, &["--insecure"]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("gcs-tui: error:"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}
