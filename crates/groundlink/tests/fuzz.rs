//! Fuzzing the ground link's decoder (frame parsing, CRC, signature and replay checks) on
//! the stable toolchain: mutations of real frames (`fuzz/corpus/ground_frame/`) must never
//! panic, signed or not. See `tests::fuzz`.

use groundlink::codec::Codec;
use groundlink::command::GroundCommand;

const KEY: [u8; 32] = [7; 32];

#[test]
fn ground_frames_never_panic_the_decoder() {
    let run = tests::fuzz::fuzz("ground_frame", &[&[0xFD], &[0xFE], &[0x01, 0x00]], |bytes| {
        let mut signed = Codec::signed(KEY, 1, 1, 191);
        let mut open = Codec::insecure(1, 191);
        let a = signed.decode(bytes);
        let b = open.decode(bytes);
        assert_eq!(signed.counters.rx_ok + signed.counters.rx_rejected(), a.len() as u32);
        assert_eq!(open.counters.rx_ok + open.counters.rx_rejected(), b.len() as u32);
    });
    assert!(run.executions > 0);
}

/// The seed corpus is one signed and one unsigned frame of every command, as the ground
/// station sends them: written here into a temporary folder (`FUZZ_WRITE_SEEDS=1` writes
/// the corpus itself), and every committed seed decodes as one accepted frame.
#[test]
fn the_seeds_are_frames_the_link_accepts() {
    let tmp = tests::TempDir::new("ground-seeds");
    let dir = if std::env::var_os("FUZZ_WRITE_SEEDS").is_some() {
        tests::root().join("fuzz/corpus/ground_frame")
    } else {
        tmp.path().to_path_buf()
    };
    std::fs::create_dir_all(&dir).expect("corpus folder");
    let mut signed = Codec::signed(KEY, 2, 255, 190);
    let mut open = Codec::insecure(255, 190);
    for c in GroundCommand::ALL {
        let m = c.to_message(1, groundlink::AIR_COMPONENT, 0);
        std::fs::write(dir.join(format!("{}-signed", c.name())), signed.encode(&m.clone().into())).expect("seed");
        std::fs::write(dir.join(format!("{}-unsigned", c.name())), open.encode(&m.into())).expect("seed");
    }
    for seed in tests::fuzz::seeds("ground_frame") {
        let mut signed = Codec::signed(KEY, 1, 1, 191);
        let mut open = Codec::insecure(1, 191);
        let ok = |r: Vec<Result<_, _>>| r.len() == 1 && r[0].is_ok();
        assert!(ok(signed.decode(&seed)) || ok(open.decode(&seed)), "a seed that is not an accepted frame");
    }
}
