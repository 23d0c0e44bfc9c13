//! Board snapshots (`chip::Board::restore`): no panic on any bytes. Half the inputs are used as
//! they are (the frame's magic, version, length and checksum must refuse them); the other half are
//! wrapped in a valid frame first, so that the JSON payload and the state checks behind the
//! checksum are fuzzed too. Whatever is accepted must step and snapshot again.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&mode, rest)) = data.split_first() else { return };
    let framed;
    let bytes = if mode % 2 == 0 {
        rest
    } else {
        framed = chip::encode_frame(chip::BOARD_SNAPSHOT_KIND, rest);
        &framed[..]
    };
    if let Ok(mut board) = chip::Board::restore(bytes) {
        let again = board.snapshot().expect("a restored board snapshots");
        let copy = chip::Board::restore(&again).expect("a board's own snapshot restores");
        assert_eq!(copy.state_hash(), board.state_hash());
        for _ in 0..3 {
            let _ = board.step(&chip::HostInputs::default());
        }
    }
});
