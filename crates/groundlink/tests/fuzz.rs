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

/// Writes the seed corpus: one signed and one unsigned frame of every command. Run once
/// with `cargo test -p groundlink --test fuzz -- --ignored`.
#[test]
#[ignore]
fn write_seeds() {
    let dir = tests::root().join("fuzz/corpus/ground_frame");
    std::fs::create_dir_all(&dir).expect("corpus folder");
    let mut signed = Codec::signed(KEY, 2, 255, 190);
    let mut open = Codec::insecure(255, 190);
    for c in GroundCommand::ALL {
        let m = c.to_message(1, groundlink::AIR_COMPONENT, 0);
        std::fs::write(dir.join(format!("{}-signed", c.name())), signed.encode(&m.clone().into())).expect("seed");
        std::fs::write(dir.join(format!("{}-unsigned", c.name())), open.encode(&m.into())).expect("seed");
    }
}
