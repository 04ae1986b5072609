//! The seed corpora are what the real parts send: regenerated from them here and compared
//! with the committed files (`FUZZ_WRITE_SEEDS=1` rewrites them).

use mavlink::MavHeader;

use fuzz_targets::GROUND_KEY;
use groundlink::codec::Codec;
use groundlink::command::GroundCommand;

#[test]
fn the_seeds_are_what_the_simulated_px4_sends() {
    let tmp = tests::TempDir::new("px4-seeds");
    let dir = if std::env::var_os("FUZZ_WRITE_SEEDS").is_some() {
        tests::root().join("fuzz/corpus/px4_messages")
    } else {
        tmp.path().to_path_buf()
    };
    std::fs::create_dir_all(&dir).expect("corpus folder");
    let px4 = sim::px4::Px4Sim::new(sim::arena::Arena::paper_default(), Default::default(), Default::default());
    let header = MavHeader { system_id: 1, component_id: 1, sequence: 0 };
    let mut all = Vec::new();
    for name in sim::px4::STREAMS.iter().map(|(n, _)| *n) {
        let mut bytes = Vec::new();
        mavlink::write_v2_msg(&mut bytes, header, &px4.telemetry(name)).expect("encode");
        std::fs::write(dir.join(name), &bytes).expect("seed");
        all.extend(bytes);
    }
    mavlink::write_v2_msg(&mut all, header, &px4.heartbeat()).expect("encode");
    std::fs::write(dir.join("all"), &all).expect("seed");
    let fresh = std::fs::read(dir.join("all")).expect("written");
    let committed = std::fs::read(tests::root().join("fuzz/corpus/px4_messages/all")).expect("committed seed");
    assert_eq!(fresh, committed, "the corpus is stale: FUZZ_WRITE_SEEDS=1 rewrites it");
}

#[test]
fn the_seeds_are_frames_the_link_accepts() {
    let tmp = tests::TempDir::new("ground-seeds");
    let dir = if std::env::var_os("FUZZ_WRITE_SEEDS").is_some() {
        tests::root().join("fuzz/corpus/ground_frame")
    } else {
        tmp.path().to_path_buf()
    };
    std::fs::create_dir_all(&dir).expect("corpus folder");
    let mut signed = Codec::signed(GROUND_KEY, 2, 255, 190);
    let mut open = Codec::insecure(255, 190);
    for c in GroundCommand::ALL {
        let m = c.to_message(1, groundlink::AIR_COMPONENT, 0);
        std::fs::write(dir.join(format!("{}-signed", c.name())), signed.encode(&m.clone().into())).expect("seed");
        std::fs::write(dir.join(format!("{}-unsigned", c.name())), open.encode(&m.into())).expect("seed");
    }
    for seed in tests::fuzz::seeds("ground_frame") {
        let mut signed = Codec::signed(GROUND_KEY, 1, 1, 191);
        let mut open = Codec::insecure(1, 191);
        let ok = |r: Vec<Result<_, _>>| r.len() == 1 && r[0].is_ok();
        assert!(ok(signed.decode(&seed)) || ok(open.decode(&seed)), "a seed that is not an accepted frame");
    }
}
