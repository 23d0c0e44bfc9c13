//! Board snapshots: a running board's complete state as bytes, and back.
//!
//! A snapshot is a frame ([`encode_frame`]) around a JSON payload. The frame is 32 bytes of header
//! and then the payload:
//!
//! | bytes | field |
//! | --- | --- |
//! | 0..8 | magic `BMU-SNAP` |
//! | 8..12 | frame format version, u32 little-endian ([`SNAPSHOT_FORMAT_VERSION`]) |
//! | 12..16 | payload kind, four ASCII bytes (`BORD` for a board; callers pick their own) |
//! | 16..24 | payload length in bytes, u64 little-endian |
//! | 24..32 | FNV-1a 64 of bytes 8..24 followed by the payload, u64 little-endian |
//!
//! so a truncated, extended or bit-flipped file is refused before anything is parsed. The board
//! payload holds the chip config, the options that change results, the step count and counters,
//! the host sources and, per core, its image (as grown so far), the live weights and delays, every
//! dynamic variable (u, v, refractory counters, the dendritic accumulator ring, in-flight spikes and
//! currents), the noise stream and the learning engines (traces, clocks, tags, rewards).
//!
//! Restoring rebuilds the board from the saved images with [`Board::new`] (so every limit is checked
//! again and every derived table is recomputed rather than trusted) and then puts the dynamic state
//! back, refusing any part whose shape does not match what the images imply. The worker-thread
//! pool is not state: it is rebuilt from the saved thread setting.

use serde::{Deserialize, Serialize};

use crate::board::{Board, BoardOptions};
use crate::config::BoardSpec;
use crate::core::{InputSpike, StepCounters};
use crate::error::{ChipError, OverflowKind};
use crate::ids::CompartmentIdx;
use crate::image::{BoardImage, CoreImage, HostSource};
use crate::learning::{LearningEngine, RewardChannelIdx, TRACE_MAX};
use crate::prng::CorePrng;

/// The version of the frame and of the board payload; [`Board::restore`] refuses any other.
pub const SNAPSHOT_FORMAT_VERSION: u32 = 1;
/// The first eight bytes of every snapshot.
pub const SNAPSHOT_MAGIC: [u8; 8] = *b"BMU-SNAP";
/// Length of the frame header in front of the payload.
pub const SNAPSHOT_HEADER_BYTES: usize = 32;
/// The payload kind of a board snapshot.
pub const BOARD_SNAPSHOT_KIND: [u8; 4] = *b"BORD";
/// Most worker threads a restored board may ask for (a corrupted setting must not fork-bomb).
pub const SNAPSHOT_MAX_THREADS: usize = 4096;

/// Why a snapshot was refused. None of these is a bug in the chip crate except `Internal`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SnapshotError {
    #[error("truncated snapshot: {found} bytes, the header alone needs {SNAPSHOT_HEADER_BYTES}")]
    TooShort { found: usize },
    #[error("not a bmu snapshot (the file does not start with `BMU-SNAP`)")]
    BadMagic,
    #[error("snapshot format version {found}: this bmu reads version {supported}")]
    UnsupportedVersion { found: u32, supported: u32 },
    #[error("snapshot holds a `{found}` payload, expected `{expected}`")]
    WrongKind { found: String, expected: String },
    #[error("truncated or extended snapshot: the header declares {declared} payload bytes, {found} present")]
    LengthMismatch { declared: u64, found: u64 },
    #[error("corrupted snapshot: checksum {computed:016x} does not match the stored {stored:016x}")]
    ChecksumMismatch { stored: u64, computed: u64 },
    /// The payload is not the expected JSON (position given by serde_json as line and column).
    #[error("snapshot payload does not decode: {0}")]
    Decode(String),
    /// The payload decodes but does not describe a state the saved images can have.
    #[error("inconsistent snapshot: {0}")]
    Inconsistent(String),
    /// The saved chip config or images are refused by the chip model.
    #[error("snapshot holds an image the chip refuses: {0}")]
    Chip(ChipError),
    #[error("internal error while writing a snapshot (a bug in the chip crate): {0}")]
    Internal(String),
}

/// FNV-1a, 64 bits: a few lines, no dependency, and any single changed byte changes it.
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    fnv1a64_continue(0xcbf2_9ce4_8422_2325, bytes)
}

fn fnv1a64_continue(mut h: u64, bytes: &[u8]) -> u64 {
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

fn frame_checksum(header_fields: &[u8], payload: &[u8]) -> u64 {
    fnv1a64_continue(fnv1a64(header_fields), payload)
}

/// Wraps `payload` in the snapshot header (magic, version, kind, length, checksum).
pub fn encode_frame(kind: [u8; 4], payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(SNAPSHOT_HEADER_BYTES + payload.len());
    out.extend_from_slice(&SNAPSHOT_MAGIC);
    out.extend_from_slice(&SNAPSHOT_FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&kind);
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    let checksum = frame_checksum(&out[8..24], payload);
    out.extend_from_slice(&checksum.to_le_bytes());
    out.extend_from_slice(payload);
    out
}

fn kind_text(kind: &[u8]) -> String {
    kind.iter().map(|&b| if b.is_ascii_graphic() { b as char } else { '?' }).collect()
}

/// Checks the header of `bytes` and returns the payload. Every check happens before the payload is
/// looked at: magic, version, kind, length, then checksum.
pub fn decode_frame(bytes: &[u8], kind: [u8; 4]) -> Result<&[u8], SnapshotError> {
    if bytes.len() < SNAPSHOT_HEADER_BYTES {
        if bytes.len() < SNAPSHOT_MAGIC.len() || bytes[..SNAPSHOT_MAGIC.len()] == SNAPSHOT_MAGIC {
            return Err(SnapshotError::TooShort { found: bytes.len() });
        }
        return Err(SnapshotError::BadMagic);
    }
    let word = |range: std::ops::Range<usize>| -> [u8; 8] {
        let mut w = [0u8; 8];
        w[..range.len()].copy_from_slice(&bytes[range]);
        w
    };
    if bytes[..8] != SNAPSHOT_MAGIC {
        return Err(SnapshotError::BadMagic);
    }
    let version = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]);
    if version != SNAPSHOT_FORMAT_VERSION {
        return Err(SnapshotError::UnsupportedVersion { found: version, supported: SNAPSHOT_FORMAT_VERSION });
    }
    if bytes[12..16] != kind {
        return Err(SnapshotError::WrongKind {
            found: kind_text(&bytes[12..16]),
            expected: kind_text(&kind),
        });
    }
    let declared = u64::from_le_bytes(word(16..24));
    let payload = &bytes[SNAPSHOT_HEADER_BYTES..];
    if declared != payload.len() as u64 {
        return Err(SnapshotError::LengthMismatch { declared, found: payload.len() as u64 });
    }
    let stored = u64::from_le_bytes(word(24..32));
    let computed = frame_checksum(&bytes[8..24], payload);
    if stored != computed {
        return Err(SnapshotError::ChecksumMismatch { stored, computed });
    }
    Ok(payload)
}

// ---- The board payload ---------------------------------------------------------------------------

/// One learning profile's engine and the synapse variables only learning has.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ProfileState {
    engine: LearningEngine,
    weight: Vec<i16>,
    delay: Vec<u8>,
    tag: Vec<i16>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct LearningState {
    profiles: Vec<ProfileState>,
    reward_now: Vec<RewardChannelIdx>,
    reward_next: Vec<RewardChannelIdx>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct CoreState {
    /// The image as it is now (growth included). Plastic weights in it may be stale: the live
    /// ones are `syn_weight` / `syn_delay`, exactly as on the running board.
    image: CoreImage,
    syn_weight: Vec<i16>,
    syn_delay: Vec<u8>,
    u: Vec<i32>,
    v: Vec<i32>,
    refractory: Vec<u8>,
    ring_len: usize,
    ring: Vec<i64>,
    prng: CorePrng,
    spiked: Vec<CompartmentIdx>,
    inbox_now: Vec<InputSpike>,
    inbox_next: Vec<InputSpike>,
    currents_now: Vec<(u32, i32)>,
    currents_next: Vec<(u32, i32)>,
    counters: StepCounters,
    first_overflow: Option<(CompartmentIdx, OverflowKind)>,
    next_step_hint: u64,
    at_rest: bool,
    learning_error: Option<String>,
    learning: Option<LearningState>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct BoardState {
    spec: BoardSpec,
    options: BoardOptions,
    time: u64,
    last: StepCounters,
    totals: StepCounters,
    pending_weight_writes: u64,
    host_sources: Vec<HostSource>,
    cores: Vec<CoreState>,
}

fn capture(board: &Board) -> BoardState {
    let cores = board
        .cores
        .iter()
        .map(|c| CoreState {
            image: c.image.clone(),
            syn_weight: c.syn_weight.clone(),
            syn_delay: c.syn_delay.clone(),
            u: c.u.clone(),
            v: c.v.clone(),
            refractory: c.refractory.clone(),
            ring_len: c.ring_len,
            ring: c.ring.clone(),
            prng: c.prng.clone(),
            spiked: c.spiked.clone(),
            inbox_now: c.inbox_now.clone(),
            inbox_next: c.inbox_next.clone(),
            currents_now: c.currents_now.clone(),
            currents_next: c.currents_next.clone(),
            counters: c.counters,
            first_overflow: c.first_overflow,
            next_step_hint: c.next_step_hint,
            at_rest: c.at_rest,
            learning_error: c.learning_error.clone(),
            learning: c.learning.as_deref().map(|l| LearningState {
                profiles: l
                    .tables
                    .iter()
                    .map(|t| ProfileState {
                        engine: t.engine.clone(),
                        weight: t.weight.clone(),
                        delay: t.delay.clone(),
                        tag: t.tag.clone(),
                    })
                    .collect(),
                reward_now: l.reward_now.clone(),
                reward_next: l.reward_next.clone(),
            }),
        })
        .collect();
    BoardState {
        spec: board.spec.clone(),
        options: board.options,
        time: board.time,
        last: board.last,
        totals: board.totals,
        pending_weight_writes: board.pending_weight_writes,
        host_sources: board.host_sources.clone(),
        cores,
    }
}

fn inconsistent(message: String) -> SnapshotError {
    SnapshotError::Inconsistent(message)
}

fn same_len(what: &str, core: &str, found: usize, expected: usize) -> Result<(), SnapshotError> {
    if found == expected {
        Ok(())
    } else {
        Err(inconsistent(format!("{core}: {what} has {found} entries, the image implies {expected}")))
    }
}

/// Fields of a learning engine that are state: they may hold any value of the shape a fresh engine
/// for the same profile has (lists that start empty may grow). Every other field is derived from
/// the profile and the synapse layout and must equal what a fresh engine builds. A field the engine
/// gains later is therefore taken as derived: a snapshot is refused (loudly, in the restore tests)
/// rather than a hostile value trusted.
const ENGINE_STATE_FIELDS: &[&str] = &[
    "values",
    "last_spike",
    "history",
    "spiked",
    "live",
    "listed",
    "rebuilt",
    "graded_reward",
    "pre_spiked",
    "post_spiked",
    "seen",
    "completed",
    "last_updates",
];
/// State fields holding trace values, which never exceed `TRACE_MAX`.
const ENGINE_TRACE_FIELDS: &[&str] = &["values", "history", "graded_reward", "traces"];
/// State fields listing owners (axons, compartments, channels) by index: each below `n_owners`.
const ENGINE_OWNER_LIST_FIELDS: &[&str] = &["spiked", "live", "rebuilt"];

#[derive(Clone, Copy)]
struct EngineWalk {
    derived: bool,
    trace: bool,
    /// `Some(n)` inside an owner list of a bank with `n` owners.
    owners: Option<u64>,
    /// `Some(n)` inside a bank's spike times, which index its `n`-step history.
    times: Option<u64>,
}

/// Compares a saved engine (as JSON) with a freshly built one: derived fields equal, state fields
/// of the same shape (lists that start empty may have any length), trace values and owner indices
/// in range. `path` names the place for the error.
fn check_engine_value(
    saved: &serde_json::Value,
    fresh: &serde_json::Value,
    walk: EngineWalk,
    path: &str,
) -> Result<(), String> {
    use serde_json::Value;
    match (saved, fresh) {
        (Value::Object(a), Value::Object(b)) => {
            if a.len() != b.len() || a.keys().any(|k| !b.contains_key(k)) {
                return Err(format!("{path}: fields differ from the engine the profile builds"));
            }
            let n_owners = b.get("n_owners").and_then(Value::as_u64);
            let history_len = b.get("history_len").and_then(Value::as_u64);
            for (k, va) in a {
                let key = k.as_str();
                let inner = EngineWalk {
                    derived: walk.derived && !ENGINE_STATE_FIELDS.contains(&key),
                    trace: walk.trace || ENGINE_TRACE_FIELDS.contains(&key),
                    owners: if ENGINE_OWNER_LIST_FIELDS.contains(&key) { n_owners } else { walk.owners },
                    times: if key == "last_spike" { history_len } else { walk.times },
                };
                check_engine_value(va, &b[k], inner, &format!("{path}.{k}"))?;
            }
            Ok(())
        }
        (a, b) if walk.derived => {
            if a == b {
                Ok(())
            } else {
                Err(format!("{path}: {a} differs from {b}, which the profile implies"))
            }
        }
        (Value::Array(a), Value::Array(b)) => {
            if let Some(n) = walk.owners {
                if a.len() as u64 > n {
                    return Err(format!("{path}: lists {} owners, the bank has {n}", a.len()));
                }
            }
            if b.is_empty() {
                // A list that grows while the engine runs: check each entry on its own.
                for (i, va) in a.iter().enumerate() {
                    if va.is_array() || va.is_object() {
                        return Err(format!("{path}[{i}]: wrong shape"));
                    }
                    check_engine_value(va, &Value::Null, walk, &format!("{path}[{i}]"))?;
                }
                return Ok(());
            }
            if a.len() != b.len() {
                return Err(format!("{path}: {} entries, the profile implies {}", a.len(), b.len()));
            }
            for (i, (va, vb)) in a.iter().zip(b).enumerate() {
                check_engine_value(va, vb, walk, &format!("{path}[{i}]"))?;
            }
            Ok(())
        }
        (a, b) => {
            let scalar = |v: &Value| !matches!(v, Value::Array(_) | Value::Object(_));
            if !(scalar(a) && scalar(b)) {
                return Err(format!("{path}: wrong shape"));
            }
            if let Some(x) = a.as_u64() {
                if walk.trace && x > u64::from(TRACE_MAX) {
                    return Err(format!("{path}: trace value {x}, allowed 0..={TRACE_MAX}"));
                }
                if let Some(n) = walk.owners {
                    if x >= n {
                        return Err(format!("{path}: owner {x}, the bank has {n}"));
                    }
                }
                if let Some(n) = walk.times {
                    if x >= n {
                        return Err(format!(
                            "{path}: spike time {x}, the epoch has {} steps",
                            n.saturating_sub(1)
                        ));
                    }
                }
            }
            Ok(())
        }
    }
}

fn engine_json(engine: &LearningEngine) -> Result<serde_json::Value, SnapshotError> {
    serde_json::to_value(engine).map_err(|e| SnapshotError::Internal(format!("learning engine to JSON: {e}")))
}

/// Largest step count or counter a snapshot may hold: far beyond any run (2^60 steps), and far
/// enough from u64::MAX that the sums of later steps cannot overflow.
pub const SNAPSHOT_MAX_COUNT: u64 = 1 << 60;
/// Largest magnitude of a pending (delayed) dendritic input a snapshot may hold.
const SNAPSHOT_MAX_PENDING_INPUT: u64 = 1 << 48;

fn check_count(what: &str, value: u64) -> Result<(), SnapshotError> {
    if value > SNAPSHOT_MAX_COUNT {
        return Err(inconsistent(format!("{what} = {value}: allowed 0..=2^60")));
    }
    Ok(())
}

fn check_counters(what: &str, c: &StepCounters) -> Result<(), SnapshotError> {
    for (name, v) in [
        ("spikes", c.spikes),
        ("synaptic_events", c.synaptic_events),
        ("axon_spikes", c.axon_spikes),
        ("overflow_q", c.overflow_q),
        ("overflow_u", c.overflow_u),
        ("overflow_u2", c.overflow_u2),
        ("host_weight_writes", c.host_weight_writes),
        ("learning_updates", c.learning_updates),
    ] {
        check_count(&format!("{what}.{name}"), v)?;
    }
    Ok(())
}

fn rebuild(state: BoardState) -> Result<Board, SnapshotError> {
    state.spec.check_consistency("snapshot").map_err(|e| inconsistent(e.to_string()))?;
    check_count("time", state.time)?;
    check_count("pending_weight_writes", state.pending_weight_writes)?;
    check_counters("last", &state.last)?;
    check_counters("totals", &state.totals)?;
    if state.options.threads > SNAPSHOT_MAX_THREADS {
        return Err(inconsistent(format!(
            "threads = {}: allowed 0..={SNAPSHOT_MAX_THREADS}",
            state.options.threads
        )));
    }
    if state.options.min_cores_per_thread as u64 > state.spec.total_cores().max(1) {
        // More than the board has means "never parallel"; a larger value is no state a board
        // reaches by itself, and doubling it would overflow.
        return Err(inconsistent(format!(
            "min_cores_per_thread = {}: allowed 0..={} (the board's cores)",
            state.options.min_cores_per_thread,
            state.spec.total_cores().max(1)
        )));
    }
    let mut cores = state.cores;
    let images: Vec<CoreImage> = cores.iter_mut().map(|c| std::mem::take(&mut c.image)).collect();
    let image = BoardImage { cores: images, host_sources: state.host_sources };
    let mut board = Board::new(&state.spec, image, state.options).map_err(SnapshotError::Chip)?;
    for (slot, (rt, saved)) in board.cores.iter_mut().zip(cores).enumerate() {
        let name = format!("core slot {slot} ({})", rt.address());
        let n = rt.n_compartments();
        same_len("syn_weight", &name, saved.syn_weight.len(), rt.syn_weight.len())?;
        same_len("syn_delay", &name, saved.syn_delay.len(), rt.syn_delay.len())?;
        same_len("u", &name, saved.u.len(), n)?;
        same_len("v", &name, saved.v.len(), n)?;
        same_len("refractory", &name, saved.refractory.len(), n)?;
        if saved.ring_len != rt.ring_len {
            return Err(inconsistent(format!(
                "{name}: delay ring of {} slots, the image implies {}",
                saved.ring_len, rt.ring_len
            )));
        }
        same_len("ring", &name, saved.ring.len(), rt.ring_len * n)?;
        check_count("next_step_hint", saved.next_step_hint)?;
        // Pending input is a sum of delivered weights (at most 2^21 each, a core's synapses
        // at most a few million): anything near i64's range is not a state the chip can reach,
        // and later additions to it could overflow.
        if saved.ring.iter().any(|q| q.unsigned_abs() > SNAPSHOT_MAX_PENDING_INPUT) {
            return Err(inconsistent(format!("{name}: pending input beyond ±2^48")));
        }
        check_counters(&format!("{name} counters"), &saved.counters)?;
        let compartment_ok = |c: u32| (c as usize) < n;
        if !saved.spiked.iter().all(|c| compartment_ok(c.0)) || !saved.spiked.windows(2).all(|w| w[0] < w[1])
        {
            return Err(inconsistent(format!("{name}: spiked compartments out of range or not ascending")));
        }
        for s in saved.inbox_now.iter().chain(&saved.inbox_next) {
            match rt.atoms_of(s.axon.index()) {
                Some(atoms) if s.atom < atoms => {}
                _ => {
                    return Err(inconsistent(format!(
                        "{name}: in-flight spike to input axon {} atom {} which does not exist",
                        s.axon, s.atom
                    )))
                }
            }
        }
        if !saved.currents_now.iter().chain(&saved.currents_next).all(|&(c, _)| compartment_ok(c)) {
            return Err(inconsistent(format!(
                "{name}: pending current into a compartment that does not exist"
            )));
        }
        if saved.first_overflow.is_some_and(|(c, _)| !compartment_ok(c.0)) {
            return Err(inconsistent(format!("{name}: overflow at a compartment that does not exist")));
        }
        match (rt.learning.as_deref_mut(), saved.learning) {
            (None, None) => {}
            (Some(l), Some(saved_l)) => {
                let channels = rt.image.reward_channels;
                if !saved_l.reward_now.iter().chain(&saved_l.reward_next).all(|c| c.0 < channels) {
                    return Err(inconsistent(format!(
                        "{name}: reward spike on a channel that does not exist"
                    )));
                }
                same_len("learning profiles", &name, saved_l.profiles.len(), l.tables.len())?;
                for (p, (table, saved_p)) in l.tables.iter_mut().zip(saved_l.profiles).enumerate() {
                    let here = format!("{name} learning profile {p}");
                    same_len("weight", &here, saved_p.weight.len(), table.weight.len())?;
                    same_len("delay", &here, saved_p.delay.len(), table.delay.len())?;
                    same_len("tag", &here, saved_p.tag.len(), table.tag.len())?;
                    if saved_p.engine.profile() != table.engine.profile()
                        || saved_p.engine.strategies() != table.engine.strategies()
                        || saved_p.engine.shape() != table.engine.shape()
                    {
                        return Err(inconsistent(format!(
                            "{here}: the engine's profile or shape differs from the image's"
                        )));
                    }
                    let (a, b) = (engine_json(&saved_p.engine)?, engine_json(&table.engine)?);
                    check_engine_value(
                        &a,
                        &b,
                        EngineWalk { derived: true, trace: false, owners: None, times: None },
                        "engine",
                    )
                    .map_err(|e| inconsistent(format!("{here}: {e}")))?;
                    let mut engine = saved_p.engine;
                    engine.adopt_plan(&mut table.engine);
                    table.engine = engine;
                    table.weight = saved_p.weight;
                    table.delay = saved_p.delay;
                    table.tag = saved_p.tag;
                }
                l.reward_now = saved_l.reward_now;
                l.reward_next = saved_l.reward_next;
            }
            (Some(_), None) => {
                return Err(inconsistent(format!("{name}: has learning profiles but no learning state")))
            }
            (None, Some(_)) => {
                return Err(inconsistent(format!(
                    "{name}: learning state for a core without learning profiles"
                )))
            }
        }
        rt.syn_weight = saved.syn_weight;
        rt.refresh_compact_weights();
        rt.syn_delay = saved.syn_delay;
        rt.u = saved.u;
        rt.v = saved.v;
        rt.refractory = saved.refractory;
        rt.ring = saved.ring;
        rt.prng = saved.prng;
        rt.spiked = saved.spiked;
        rt.inbox_now = saved.inbox_now;
        rt.inbox_next = saved.inbox_next;
        rt.currents_now = saved.currents_now;
        rt.currents_next = saved.currents_next;
        rt.counters = saved.counters;
        rt.first_overflow = saved.first_overflow;
        rt.next_step_hint = saved.next_step_hint;
        rt.at_rest = saved.at_rest;
        rt.learning_error = saved.learning_error;
    }
    board.time = state.time;
    board.last = state.last;
    board.totals = state.totals;
    board.pending_weight_writes = state.pending_weight_writes;
    Ok(board)
}

impl Board {
    /// The board's complete state as a framed, checksummed snapshot (see the module docs).
    pub fn snapshot(&self) -> Result<Vec<u8>, SnapshotError> {
        let payload = serde_json::to_vec(&capture(self))
            .map_err(|e| SnapshotError::Internal(format!("board to JSON: {e}")))?;
        Ok(encode_frame(BOARD_SNAPSHOT_KIND, &payload))
    }

    /// A board that continues exactly where the one that wrote `bytes` was: stepping both gives
    /// the same spikes, state and [`Board::state_hash`]. Never panics on any input.
    pub fn restore(bytes: &[u8]) -> Result<Board, SnapshotError> {
        let payload = decode_frame(bytes, BOARD_SNAPSHOT_KIND)?;
        let state: BoardState =
            serde_json::from_slice(payload).map_err(|e| SnapshotError::Decode(e.to_string()))?;
        rebuild(state)
    }
}

/// A board serializes as its snapshot payload (without the frame), so that agents holding a
/// board can derive `Serialize`/`Deserialize`; deserializing runs every check of [`Board::restore`].
impl Serialize for Board {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        capture(self).serialize(serializer)
    }
}

impl<'de> Deserialize<'de> for Board {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let state = BoardState::deserialize(deserializer)?;
        rebuild(state).map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::board::{AxonSpike, CurrentInjection, HostInputs};
    use crate::ids::{AxonIdx, CoreAddress, CoreSlot, HostSourceIdx, SynapseEntryIdx, SynapseGroupIdx};
    use crate::image::{
        AxonTarget, CompartmentParams, CoreNoise, InputAxon, RewardOutput, SynapseEntry, SynapseGroup,
        SynapseRow,
    };
    use crate::learning::{LearningProfile, ProfileKind, TraceParams, TraceSet};

    struct Lcg(u64);
    impl Lcg {
        fn below(&mut self, n: u64) -> u64 {
            self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (self.0 >> 33) % n.max(1)
        }
    }

    const N_CX: usize = 12;

    /// Three cores on two chips: noise on core 0, synaptic delays everywhere, and on core 2 a
    /// reward-modulated rule that also learns delays and tags, fed by a reward output of core 0.
    fn mixed_board(threads: usize) -> Board {
        let mut spec = BoardSpec::loihi1();
        spec.n_chips = 2;
        let addresses = [CoreAddress::new(0, 0), CoreAddress::new(1, 0), CoreAddress::new(1, 1)];
        let mut rng = Lcg(11);
        let mut cores = Vec::new();
        for (c, &address) in addresses.iter().enumerate() {
            let mut core = CoreImage::new(address);
            if c == 0 {
                core.noise = CoreNoise { exp: 7, mant_offset: 0, at_membrane: false };
            }
            for i in 0..N_CX {
                core.push_compartment(CompartmentParams {
                    decay_u: [0u16, 400, 4095][i % 3],
                    decay_v: [0u16, 256, 2000][i % 3],
                    vth_mant: [20u32, 60, 200][i % 3],
                    bias_mant: if i % 4 == 0 { 30 } else { 0 },
                    refract_delay: [1u8, 2][i % 2],
                    noise_enabled: c == 0 && i % 2 == 0,
                    ..Default::default()
                });
            }
            let plastic = c == 2;
            core.synapse_groups.push(SynapseGroup {
                plastic,
                learning_profile: plastic.then_some(0),
                delay_bits: 6,
                ..Default::default()
            });
            for _ in 0..4 {
                let mut row = SynapseRow::default();
                for _ in 0..4 {
                    row.targets.push(rng.below(N_CX as u64) as u16);
                    row.weight_mant.push(rng.below(200) as i16 + 20);
                    row.delays.push(rng.below(4) as u8);
                }
                core.synapse_entries.push(SynapseEntry { group: SynapseGroupIdx(0), rows: vec![row] });
            }
            for e in 0..4 {
                core.input_axons.push(InputAxon { entry: SynapseEntryIdx(e), compartment_base: 0 });
            }
            if plastic {
                let program = microcode::parse_program(
                    "dw = 2^-2*u0*x1*r0 - 2^-4*y0*x1; dd = 2^-3*x0*y1; dt = 2^-1*u0*x1 - 2^-1*u0*t",
                    &microcode::LearningLimits::default(),
                )
                .expect("the test rule parses");
                let mut profile = LearningProfile::new(ProfileKind::Loihi1, program);
                profile.t_epoch = 2;
                profile.traces = TraceSet {
                    x1: Some(TraceParams { impulse: 20.5, tau: 3 }),
                    y1: Some(TraceParams { impulse: 10.25, tau: 2 }),
                    ..Default::default()
                };
                core.learning_profiles.push(profile);
                core.reward_channels = 1;
            }
            cores.push(core);
        }
        cores[0].reward_outputs.push(RewardOutput {
            compartment: CompartmentIdx(1),
            core: addresses[2],
            channel: RewardChannelIdx(0),
        });
        for (c, core) in cores.iter_mut().enumerate() {
            for i in 0..N_CX {
                let d = (c + 1 + i) % addresses.len();
                core.output_axons[i].push(AxonTarget {
                    core: addresses[d],
                    axon: AxonIdx(rng.below(4) as u32),
                    atom: 0,
                });
            }
        }
        let host_sources = (0..6)
            .map(|s| HostSource {
                destinations: vec![AxonTarget {
                    core: addresses[s % 3],
                    axon: AxonIdx((s % 4) as u32),
                    atom: 0,
                }],
            })
            .collect();
        let options =
            BoardOptions { threads, min_cores_per_thread: 1, master_seed: 99, ..Default::default() };
        Board::new(&spec, BoardImage { cores, host_sources }, options).expect("the test board is valid")
    }

    fn inputs(t: u64) -> HostInputs {
        let mut rng = Lcg(t.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 5);
        let mut h = HostInputs::default();
        for s in 0..6 {
            if rng.below(3) == 0 {
                h.source_spikes.push(HostSourceIdx(s));
            }
        }
        h.axon_spikes.push(AxonSpike { core: CoreSlot(2), axon: AxonIdx(rng.below(4) as u32), atom: 0 });
        h.currents.push(CurrentInjection {
            core: CoreSlot(rng.below(3) as u32),
            compartment: CompartmentIdx(rng.below(N_CX as u64) as u32),
            current: rng.below(20_000) as i32,
        });
        h
    }

    /// Steps `board` from its time to `until`, growing it at step 30, and returns per step the
    /// state hash and the spikes of every core.
    fn run(board: &mut Board, until: u64) -> Vec<(u64, Vec<Vec<CompartmentIdx>>)> {
        let mut out = Vec::new();
        while board.time() < until {
            if board.time() == 30 {
                board
                    .add_compartments(CoreSlot(1), &[CompartmentParams { vth_mant: 5, ..Default::default() }])
                    .unwrap();
                board.add_synapse(CoreSlot(1), SynapseEntryIdx(0), 0, N_CX as u16, 90, 2).unwrap();
                board.set_synapse_weight(CoreSlot(0), SynapseEntryIdx(1), 0, 0, -40).unwrap();
            }
            let t = board.time() + 1;
            board.step(&inputs(t)).unwrap();
            let spikes = (0..board.n_cores())
                .map(|c| board.core_state(CoreSlot(c as u32)).unwrap().spiked.to_vec())
                .collect();
            out.push((board.state_hash(), spikes));
        }
        out
    }

    #[test]
    fn restored_board_continues_bit_for_bit() {
        let mut reference = mixed_board(1);
        let whole = run(&mut reference, 80);
        assert!(reference.total_counters().learning_updates > 0, "the rule must run");
        assert!(reference.total_counters().spikes > 0);
        for (cut, threads) in [(0u64, 1usize), (17, 2), (30, 1), (45, 2)] {
            let mut board = mixed_board(1);
            let before = run(&mut board, cut);
            let bytes = board.snapshot().unwrap();
            drop(board);
            let mut restored = Board::restore(&bytes).unwrap();
            assert_eq!(restored.time(), cut);
            restored.set_threads(threads).unwrap();
            let after = run(&mut restored, 80);
            let joined: Vec<_> = before.into_iter().chain(after).collect();
            assert_eq!(joined.len(), whole.len());
            for (t, (a, b)) in joined.iter().zip(&whole).enumerate() {
                assert_eq!(a, b, "cut at {cut}, threads {threads}: step {} differs", t + 1);
            }
            assert_eq!(restored.total_counters(), reference.total_counters());
            assert_eq!(
                restored.synapse_delay(CoreSlot(2), SynapseEntryIdx(0), 0, 0),
                reference.synapse_delay(CoreSlot(2), SynapseEntryIdx(0), 0, 0)
            );
            assert_eq!(
                restored.synapse_tag(CoreSlot(2), SynapseEntryIdx(0), 0, 1),
                reference.synapse_tag(CoreSlot(2), SynapseEntryIdx(0), 0, 1)
            );
        }
    }

    #[test]
    fn snapshot_bytes_are_deterministic_and_serde_round_trips() {
        let mut a = mixed_board(1);
        let mut b = mixed_board(2);
        run(&mut a, 40);
        run(&mut b, 40);
        b.set_threads(1).unwrap();
        let bytes = a.snapshot().unwrap();
        assert_eq!(bytes, b.snapshot().unwrap(), "equal states give equal bytes, whatever ran them");
        assert_eq!(&bytes[..8], b"BMU-SNAP");
        let json = serde_json::to_string(&a).unwrap();
        let mut c: Board = serde_json::from_str(&json).unwrap();
        assert_eq!(c.state_hash(), a.state_hash());
        assert_eq!(run(&mut c, 60), run(&mut a, 60));
    }

    #[test]
    fn truncated_extended_and_corrupted_snapshots_are_refused() {
        let mut board = mixed_board(1);
        run(&mut board, 25);
        let bytes = board.snapshot().unwrap();
        for len in (0..bytes.len()).step_by(97).chain([1, 7, 8, 31, 32, 33, bytes.len() - 1]) {
            let err = Board::restore(&bytes[..len]).err().expect("a prefix is refused");
            assert!(
                matches!(err, SnapshotError::TooShort { .. } | SnapshotError::LengthMismatch { .. }),
                "{len}: {err}"
            );
        }
        let mut longer = bytes.clone();
        longer.push(b' ');
        assert!(matches!(Board::restore(&longer), Err(SnapshotError::LengthMismatch { .. })));
        let mut rng = Lcg(3);
        for _ in 0..300 {
            let mut bad = bytes.clone();
            let at = rng.below(bad.len() as u64) as usize;
            bad[at] ^= 1 << rng.below(8);
            let err = Board::restore(&bad).err().expect("a flipped bit is refused");
            let expected = match at {
                0..=7 => matches!(err, SnapshotError::BadMagic),
                8..=11 => matches!(err, SnapshotError::UnsupportedVersion { .. }),
                12..=15 => matches!(err, SnapshotError::WrongKind { .. }),
                16..=23 => matches!(err, SnapshotError::LengthMismatch { .. }),
                _ => matches!(err, SnapshotError::ChecksumMismatch { .. }),
            };
            assert!(expected, "byte {at}: {err}");
        }
        assert!(matches!(Board::restore(b"not a snapshot at all, not at all"), Err(SnapshotError::BadMagic)));
    }

    /// Payloads that pass the checksum (re-framed) but lie about the state are refused, not trusted.
    #[test]
    fn reframed_payloads_with_wrong_shapes_are_refused() {
        let mut board = mixed_board(1);
        run(&mut board, 25);
        let bytes = board.snapshot().unwrap();
        let payload = decode_frame(&bytes, BOARD_SNAPSHOT_KIND).unwrap();
        let value: serde_json::Value = serde_json::from_slice(payload).unwrap();
        let edits: Vec<(&str, Box<dyn Fn(&mut serde_json::Value)>)> = vec![
            ("u too short", Box::new(|v| drop(v["cores"][0]["u"].as_array_mut().unwrap().pop()))),
            ("ring length", Box::new(|v| v["cores"][1]["ring_len"] = 1.into())),
            (
                "spike to a missing axon",
                Box::new(|v| v["cores"][0]["inbox_next"] = serde_json::json!([{"axon": 99, "atom": 0}])),
            ),
            ("spiked out of range", Box::new(|v| v["cores"][0]["spiked"] = serde_json::json!([500]))),
            (
                "trace too large",
                Box::new(|v| {
                    let values = &mut v["cores"][2]["learning"]["profiles"][0]["engine"]["pre"]["values"];
                    values[0] = 200.into();
                }),
            ),
            (
                "epoch changed",
                Box::new(|v| {
                    v["cores"][2]["learning"]["profiles"][0]["engine"]["clock"]["period"] = 0.into()
                }),
            ),
            ("learning removed", Box::new(|v| v["cores"][2]["learning"] = serde_json::Value::Null)),
            ("threads", Box::new(|v| v["options"]["threads"] = 1_000_000_000u64.into())),
            ("unknown field", Box::new(|v| v["cores"][0]["surprise"] = 1.into())),
            ("image too big", Box::new(|v| v["spec"]["n_chips"] = 0.into())),
        ];
        for (what, edit) in edits {
            let mut v = value.clone();
            edit(&mut v);
            let framed = encode_frame(BOARD_SNAPSHOT_KIND, &serde_json::to_vec(&v).unwrap());
            match Board::restore(&framed) {
                Err(SnapshotError::Inconsistent(_) | SnapshotError::Decode(_) | SnapshotError::Chip(_)) => {}
                Err(e) => panic!("{what}: unexpected error kind {e}"),
                Ok(_) => panic!("{what}: accepted"),
            }
        }
    }

    /// The fuzz tier CI affords: re-framed payloads with random edits never panic the reader, and
    /// whatever it accepts steps and snapshots again. `BMU_FUZZ_CASES` sets the count.
    #[test]
    fn reframed_random_edits_never_panic() {
        let cases: u64 = std::env::var("BMU_FUZZ_CASES").ok().and_then(|s| s.parse().ok()).unwrap_or(600);
        let mut board = mixed_board(1);
        run(&mut board, 12);
        let bytes = board.snapshot().unwrap();
        let payload = decode_frame(&bytes, BOARD_SNAPSHOT_KIND).unwrap().to_vec();
        let mut rng = Lcg(0x5eed);
        let (mut accepted, started) = (0u64, std::time::Instant::now());
        for _ in 0..cases {
            let mut p = payload.clone();
            for _ in 0..1 + rng.below(4) {
                if p.is_empty() {
                    break;
                }
                let at = rng.below(p.len() as u64) as usize;
                match rng.below(4) {
                    0 => p[at] = b"0123456789-,:[]{}\"e"[rng.below(19) as usize],
                    1 => drop(p.remove(at)),
                    2 => p.insert(at, b"9"[0]),
                    _ => p.truncate(at),
                }
            }
            if let Ok(mut b) = Board::restore(&encode_frame(BOARD_SNAPSHOT_KIND, &p)) {
                accepted += 1;
                for _ in 0..2 {
                    let _ = b.step(&HostInputs::default());
                }
                assert!(Board::restore(&b.snapshot().unwrap()).is_ok());
            }
        }
        println!(
            "FUZZ target=snapshot cases={cases} accepted={accepted} seconds={:.2}",
            started.elapsed().as_secs_f64()
        );
    }
}
