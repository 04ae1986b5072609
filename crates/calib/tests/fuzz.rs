//! Fuzzing the board file parser (ours and Kalibr's aprilgrid) on the stable toolchain
//! (see `tests::fuzz`): any input gives a board or an error, never a panic.

#[test]
fn board_files_never_panic_the_parser() {
    let tokens: &[&[u8]] = &[b"tagCols: ", b"first_id: ", b"spacing: ", b"1e12", b"-5", b"\n"];
    tests::fuzz::fuzz("board_yaml", tokens, |bytes| {
        if let Ok(text) = std::str::from_utf8(bytes) {
            let _ = calib::boardfile::parse(text, "fuzz.yaml");
        }
    });
}
