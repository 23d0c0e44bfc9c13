//! The CI tier of the snapshot-reader fuzzing (the libFuzzer target is fuzz/fuzz_targets/snapshot.rs):
//! proptest over real board snapshots, fixed ChaCha seed and case counts (`BMU_FUZZ_CASES` raises
//! them, `BMU_FUZZ_SEED` changes the seed). Prints `FUZZ target=<name> cases=<n> seconds=<t>`.
//!
//! - `snapshot-bytes`: a real snapshot with 1-4 byte edits (flip, overwrite, insert, delete,
//!   truncate): any edit that changes the bytes is refused (the frame's length and checksum), with a
//!   message, and nothing panics.
//! - `snapshot-payload`: the JSON payload edited (a number replaced by an edge value: -1, 0, 2^32,
//!   10^12, u64::MAX, 0.5, a string, null, `[]`), then framed again with a valid checksum, so the
//!   checks behind the checksum are what is fuzzed: no panic, no allocation from a hostile size; an
//!   accepted board steps, snapshots and restores to the same state.
//!
//! Setting `BMU_WRITE_SNAPSHOT_CORPUS=DIR` writes the seed snapshots to DIR in the libFuzzer
//! target's input shape (a mode byte, then the bytes) for `cargo fuzz run snapshot DIR`.

#[path = "support/prop_runner.rs"]
mod prop_runner;

use chip::{
    encode_frame, AxonIdx, AxonTarget, Board, BoardImage, BoardOptions, BoardSpec, CompartmentParams,
    CoreAddress, CoreImage, CoreNoise, HostInputs, HostSource, HostSourceIdx, InputAxon, SynapseEntry,
    SynapseEntryIdx, SynapseGroup, SynapseGroupIdx, SynapseRow, BOARD_SNAPSHOT_KIND, SNAPSHOT_HEADER_BYTES,
};
use compiler::{compile, Live, Network, Options};
use proptest::prelude::*;
use proptest::test_runner::TestCaseError;

const SUITE: prop_runner::Suite = prop_runner::Suite { key_fill: 13, tag: "FUZZ" };

/// Two cores with noise, a synapse table and a host source: the dynamic state has every part.
fn small_board() -> Board {
    let spec = BoardSpec::loihi1();
    let mut image = BoardImage::default();
    for c in 0..2u32 {
        let mut core = CoreImage::new(CoreAddress::new(0, c));
        core.noise = CoreNoise { exp: 3, mant_offset: 0, at_membrane: c == 0 };
        for i in 0..4 {
            core.push_compartment(CompartmentParams {
                decay_u: 400,
                decay_v: 200,
                vth_mant: 30,
                bias_mant: 3 * i,
                bias_exp: 4,
                refract_delay: 2,
                noise_enabled: i % 2 == 0,
            });
        }
        core.synapse_groups.push(SynapseGroup::default());
        let mut row = SynapseRow::default();
        for k in 0..4u16 {
            row.weight_mant.push(40 + 10 * k as i16);
            row.targets.push(k);
        }
        core.synapse_entries.push(SynapseEntry { group: SynapseGroupIdx(0), rows: vec![row] });
        core.input_axons.push(InputAxon { entry: SynapseEntryIdx(0), compartment_base: 0 });
        for i in 0..4 {
            core.output_axons[i].push(AxonTarget {
                core: CoreAddress::new(0, 1 - c),
                axon: AxonIdx(0),
                atom: 0,
            });
        }
        image.cores.push(core);
    }
    let mut source = HostSource::default();
    source.destinations.push(AxonTarget { core: CoreAddress::new(0, 0), axon: AxonIdx(0), atom: 0 });
    image.host_sources.push(source);
    let mut board =
        Board::new(&spec, image, BoardOptions { master_seed: 5, ..BoardOptions::default() }).unwrap();
    for t in 0..25 {
        let mut inputs = HostInputs::default();
        if t % 3 == 0 {
            inputs.source_spikes.push(HostSourceIdx(0));
        }
        board.step(&inputs).unwrap();
    }
    board
}

/// The learning example network after 40 steps: traces, epoch clocks and learned weights.
fn learning_board() -> Board {
    let path = format!("{}/examples/networks/reward_learning.ron", env!("CARGO_MANIFEST_DIR"));
    let net = Network::from_ron(&std::fs::read_to_string(&path).unwrap(), &path).unwrap();
    let compiled = compile(&net, &BoardSpec::loihi1(), &Options::default()).unwrap();
    let mut live =
        Live::start(compiled, &net, BoardOptions { master_seed: net.seed, ..BoardOptions::default() })
            .unwrap();
    for _ in 0..40 {
        live.step(&[]).unwrap();
    }
    live.board
}

fn seed_snapshots() -> Vec<Vec<u8>> {
    let snapshots = vec![small_board().snapshot().unwrap(), learning_board().snapshot().unwrap()];
    if let Ok(dir) = std::env::var("BMU_WRITE_SNAPSHOT_CORPUS") {
        std::fs::create_dir_all(&dir).unwrap();
        for (i, s) in snapshots.iter().enumerate() {
            // Mode byte 0: the bytes as they are; 1: the payload, which the target frames itself.
            let mut whole = vec![0u8];
            whole.extend_from_slice(s);
            std::fs::write(format!("{dir}/seed-{i}-framed"), whole).unwrap();
            let mut payload = vec![1u8];
            payload.extend_from_slice(&s[SNAPSHOT_HEADER_BYTES..]);
            std::fs::write(format!("{dir}/seed-{i}-payload"), payload).unwrap();
        }
    }
    snapshots
}

/// A restore that succeeded must give a board that steps, snapshots and restores to itself.
fn accepted_board_is_usable(mut board: Board) -> Result<(), TestCaseError> {
    let again = board.snapshot().map_err(|e| TestCaseError::fail(format!("re-snapshot: {e}")))?;
    let copy =
        Board::restore(&again).map_err(|e| TestCaseError::fail(format!("own snapshot refused: {e}")))?;
    prop_assert_eq!(copy.state_hash(), board.state_hash());
    for _ in 0..3 {
        // An error is fine (a restored state may be one the chip refuses to step); a panic is not.
        let _ = board.step(&HostInputs::default());
    }
    Ok(())
}

#[derive(Debug, Clone)]
enum ByteEdit {
    Flip { at: usize, mask: u8 },
    Overwrite { at: usize, byte: u8 },
    Insert { at: usize, byte: u8 },
    Delete { at: usize },
    Truncate { at: usize },
}

fn byte_edit() -> impl Strategy<Value = ByteEdit> {
    // Positions are fractions of the length (in 1/65536), so one strategy fits every snapshot.
    prop_oneof![
        (any::<u16>(), 1u8..=255).prop_map(|(at, mask)| ByteEdit::Flip { at: at as usize, mask }),
        (any::<u16>(), any::<u8>()).prop_map(|(at, byte)| ByteEdit::Overwrite { at: at as usize, byte }),
        (any::<u16>(), any::<u8>()).prop_map(|(at, byte)| ByteEdit::Insert { at: at as usize, byte }),
        any::<u16>().prop_map(|at| ByteEdit::Delete { at: at as usize }),
        any::<u16>().prop_map(|at| ByteEdit::Truncate { at: at as usize }),
    ]
}

fn apply(bytes: &mut Vec<u8>, edit: &ByteEdit) {
    let pos = |at: usize, len: usize| if len == 0 { 0 } else { at * len / 65536 };
    match *edit {
        ByteEdit::Flip { at, mask } => {
            let i = pos(at, bytes.len());
            if let Some(b) = bytes.get_mut(i) {
                *b ^= mask;
            }
        }
        ByteEdit::Overwrite { at, byte } => {
            let i = pos(at, bytes.len());
            if let Some(b) = bytes.get_mut(i) {
                *b = byte;
            }
        }
        ByteEdit::Insert { at, byte } => {
            let i = pos(at, bytes.len() + 1);
            bytes.insert(i, byte);
        }
        ByteEdit::Delete { at } => {
            if !bytes.is_empty() {
                let i = pos(at, bytes.len());
                bytes.remove(i);
            }
        }
        ByteEdit::Truncate { at } => {
            let i = pos(at, bytes.len());
            bytes.truncate(i);
        }
    }
}

#[test]
fn fuzz_snapshot_byte_edits_are_refused() {
    let seeds = seed_snapshots();
    let strategy = (0..seeds.len(), prop::collection::vec(byte_edit(), 1..=4));
    prop_runner::run(&SUITE, "snapshot-bytes", 3000, strategy, |(which, edits)| {
        let original = &seeds[which];
        let mut bytes = original.clone();
        for e in &edits {
            apply(&mut bytes, e);
        }
        match Board::restore(&bytes) {
            Err(e) => prop_assert!(!e.to_string().trim().is_empty()),
            Ok(board) => {
                prop_assert!(&bytes == original, "an edited snapshot was accepted ({:?})", edits);
                accepted_board_is_usable(board)?;
            }
        }
        Ok(())
    });
}

/// The values a number in the payload is replaced by.
const EDGE_VALUES: [&str; 12] = [
    "-1",
    "0",
    "1",
    "255",
    "65536",
    "4294967296",
    "1000000000000",
    "18446744073709551615",
    "0.5",
    "\"x\"",
    "null",
    "[]",
];

/// Byte ranges of the JSON numbers in `text` (a digit run with an optional leading minus).
fn number_spans(text: &str) -> Vec<(usize, usize)> {
    let bytes = text.as_bytes();
    let mut spans = Vec::new();
    let mut i = 0;
    while i < bytes.len() {
        let starts = bytes[i].is_ascii_digit()
            || (bytes[i] == b'-' && bytes.get(i + 1).is_some_and(u8::is_ascii_digit));
        // A digit inside a string (a name, "BMU-SNAP") is not a number: require a JSON delimiter before.
        let after_delimiter = i == 0 || matches!(bytes[i - 1], b':' | b',' | b'[' | b' ');
        if starts && after_delimiter {
            let start = i;
            i += 1;
            while i < bytes.len()
                && (bytes[i].is_ascii_digit() || matches!(bytes[i], b'.' | b'e' | b'E' | b'+' | b'-'))
            {
                i += 1;
            }
            spans.push((start, i));
        } else {
            i += 1;
        }
    }
    spans
}

#[test]
fn fuzz_snapshot_payload_edits_behind_the_checksum_do_not_panic() {
    payload_edits_do_not_panic("snapshot-payload", 0..1, 2000);
}

/// The same on the learning board's snapshot. Found, and fixed (shrunk inputs saved as
/// tests/data/hostile/snapshot/learning-*.snap, replayed by `saved_snapshot_inputs_are_refused_or_usable`):
/// restore accepted edited learning-engine state and the first step panicked. An `index.pre_axon` entry 0 -> 1 trips the debug assertion
/// `index.matches(..)` in `LearningEngine::end_step` (crates/chip/src/learning/engine.rs; in
/// release the synapse index is then used to slice out of bounds, `of_pre`), and an image
/// `weight_mant` 254 -> 255 elsewhere in the payload ended, on an earlier engine revision, in the
/// trace history index `TraceBank::at` out of bounds. The engine's derived tables are trusted
/// from the file; restore (crates/chip/src/snapshot.rs) now requires every derived engine field to
/// equal a freshly built engine's.
#[test]
fn fuzz_snapshot_payload_edits_of_a_learning_board_do_not_panic() {
    payload_edits_do_not_panic("snapshot-payload-learning", 1..2, 400);
}

fn payload_edits_do_not_panic(name: &str, which_seeds: std::ops::Range<usize>, default_cases: u32) {
    let seeds = seed_snapshots();
    let payloads: Vec<(String, Vec<(usize, usize)>)> = seeds[which_seeds]
        .iter()
        .map(|s| {
            let text =
                String::from_utf8(s[SNAPSHOT_HEADER_BYTES..].to_vec()).expect("the payload is JSON text");
            let spans = number_spans(&text);
            assert!(spans.len() > 20, "the seed payload has numbers to edit");
            (text, spans)
        })
        .collect();
    let edited = |which: usize, edits: &[(u32, usize)]| {
        let (text, spans) = &payloads[which];
        // Apply from the last span to the first so that earlier offsets stay valid.
        let mut chosen: Vec<(usize, &str)> =
            edits.iter().map(|&(at, v)| ((at as usize) % spans.len(), EDGE_VALUES[v])).collect();
        chosen.sort_unstable_by(|a, b| b.0.cmp(&a.0));
        chosen.dedup_by_key(|c| c.0);
        let mut edited = text.clone();
        for (span, value) in chosen {
            let (start, end) = spans[span];
            edited.replace_range(start..end, value);
        }
        encode_frame(BOARD_SNAPSHOT_KIND, edited.as_bytes())
    };
    // `BMU_SNAPSHOT_EDIT=which,at,value` and `BMU_SNAPSHOT_EDIT_OUT=FILE` write one shrunk failing
    // input (as printed by a failure) to FILE, to save it under tests/data/hostile/snapshot/.
    if let (Ok(spec), Ok(out)) = (std::env::var("BMU_SNAPSHOT_EDIT"), std::env::var("BMU_SNAPSHOT_EDIT_OUT"))
    {
        let n: Vec<u64> = spec.split(',').map(|x| x.trim().parse().unwrap()).collect();
        std::fs::write(out, edited(n[0] as usize, &[(n[1] as u32, n[2] as usize)])).unwrap();
        return;
    }
    let strategy = (0..payloads.len(), prop::collection::vec((any::<u32>(), 0..EDGE_VALUES.len()), 1..=3));
    let accepted = std::sync::atomic::AtomicU32::new(0);
    prop_runner::run(&SUITE, name, default_cases, strategy, |(which, edits)| {
        let bytes = edited(which, &edits);
        match Board::restore(&bytes) {
            Err(e) => prop_assert!(!e.to_string().trim().is_empty()),
            Ok(board) => {
                accepted.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                accepted_board_is_usable(board)?;
            }
        }
        Ok(())
    });
    println!("FUZZ target={name} accepted={}", accepted.into_inner());
}

#[test]
fn the_seed_snapshots_restore() {
    for bytes in seed_snapshots() {
        let board = Board::restore(&bytes).unwrap();
        accepted_board_is_usable(board).unwrap();
    }
}

/// Saved regression inputs under tests/data/hostile/snapshot/ that are refused cleanly.
#[test]
fn saved_snapshot_inputs_are_refused_or_usable() {
    let dir = format!("{}/tests/data/hostile/snapshot", env!("CARGO_MANIFEST_DIR"));
    let Ok(entries) = std::fs::read_dir(&dir) else { return };
    for entry in entries.flatten() {
        let path = entry.path();
        if path.file_name().is_some_and(|n| n.to_string_lossy().starts_with("open-")) {
            // Open findings (none at present) are kept out of the replay until fixed.
            continue;
        }
        let bytes = std::fs::read(&path).unwrap();
        if let Ok(board) = Board::restore(&bytes) {
            accepted_board_is_usable(board).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        }
    }
}
