//! The README's way to try the ground station, as a test: `scripts/try-gcs.sh --check`
//! runs `air sim --wait-for-gcs` and the real `gcs-tui` binary side by side in tmux, presses
//! the keys with `tmux send-keys` and reads the screen with `tmux capture-pane`.

use std::process::Command;

use tests::{TempDir, free_udp_port};

#[test]
fn try_gcs_script_flies_arm_start_abort_through_the_terminal() {
    let dir = TempDir::new("try-gcs");
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../../scripts/try-gcs.sh");
    let out = Command::new("bash")
        .arg(script)
        .arg("--check")
        .env("AIR", env!("CARGO_BIN_EXE_air"))
        .env("GCS_TUI", tests::sibling(env!("CARGO_BIN_EXE_air"), "gcs-tui"))
        .env("GROUND", format!("127.0.0.1:{}", free_udp_port()))
        .env("SESSION", format!("ibvs-test-{}", std::process::id()))
        .env("XDG_CONFIG_HOME", dir.path())
        .env("RUN_DIR", dir.join("run"))
        .output()
        .expect("bash");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}\n{}", String::from_utf8_lossy(&out.stderr));
    assert!(text.contains("OK: armed, started, tracked tag 0, aborted, landed"), "{text}");
}
