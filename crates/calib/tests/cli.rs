//! `calib` has a real `--help`, prints boards in three formats with their board file, and
//! explains bad input.

use tests::{TempDir, run};

const CALIB: &str = env!("CARGO_BIN_EXE_calib");

#[test]
fn help_names_board_intrinsics_and_desired() {
    let (code, out, _) = run(CALIB, &["--help"]);
    assert_eq!(code, 0);
    for w in ["board", "intrinsics", "desired"] {
        assert!(out.contains(w), "calib --help mentions {w}:\n{out}");
    }
}

#[test]
fn board_writes_png_svg_and_pdf() {
    let dir = TempDir::new("calib-board");
    for (ext, magic) in [("png", &b"\x89PNG"[..]), ("svg", b"<svg"), ("pdf", b"%PDF")] {
        let out = dir.arg(&format!("board.{ext}"));
        let (code, text, err) = run(CALIB, &["board", "--rows", "4", "--cols", "5", "--dpi", "150", "--out", &out]);
        assert_eq!(code, 0, "{err}");
        assert!(text.contains("print it at 100 %"), "{text}");
        assert!(std::fs::read(&out).expect("written").starts_with(magic), "{ext}");
    }
}

#[test]
fn board_writes_the_board_file_beside_it() {
    let dir = TempDir::new("calib-board-file");
    run(CALIB, &["board", "--rows", "4", "--cols", "5", "--out", &dir.arg("board.png")]);
    let yaml = std::fs::read_to_string(dir.join("board.yaml")).expect("board file");
    for line in ["rows: 4", "cols: 5", "tag_size_m: 0.04"] {
        assert!(yaml.contains(line), "{line} in {yaml}");
    }
}

#[test]
fn a_tight_spacing_is_refused_with_its_limit() {
    let dir = TempDir::new("calib-spacing");
    let (code, _, err) = run(CALIB, &["board", "--spacing", "0.1", "--out", &dir.arg("x.png")]);
    assert_eq!(code, 1);
    assert!(err.contains("`spacing` = 0.1 must be at least 0.25"), "{err}");
}

#[test]
fn a_missing_capture_folder_is_named() {
    let dir = TempDir::new("calib-missing");
    run(CALIB, &["board", "--out", &dir.arg("board.png")]);
    let (code, _, err) = run(CALIB, &["intrinsics", "--board", &dir.arg("board.yaml"), "/nonexistent"]);
    assert_eq!(code, 1);
    assert!(err.contains("cannot read folder /nonexistent"), "{err}");
}
