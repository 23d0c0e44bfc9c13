//! `nengo-loihi-oracle/1` cases: build a chip image from the case through the `chip` crate's public
//! API, step it and compare every recorded u, v, spike, spike count, checkpoint and overflow kind.
//!
//! Each block becomes one core (block b at chip b / cores_per_chip, core b % cores_per_chip). Each
//! input neuron becomes a host spike source. The oracle delivers a source listed at step t during
//! step t+1; this checker hands the sources listed at t-1 to step t with `HostInputTiming::SameStep`
//! (the same thing, and it also covers sources listed at t = 0). The board is nengo-loihi's
//! emulator-chip: Loihi-1 arithmetic, but the per-core *resource* limits raised to what the
//! encoding can hold, because nengo-loihi's emulator runs blocks that fail hardware validation too;
//! checking those limits is the compiler's `utilization` part.

use serde::Deserialize;

use chip::{
    AxonIdx, AxonTarget, Board, BoardImage, BoardOptions, BoardSpec, CompartmentParams, CoreAddress,
    CoreImage, CoreNoise, CoreSlot, HostInputTiming, HostInputs, HostSource, HostSourceIdx, InputAxon,
    NoiseDraws, SynapseEntry, SynapseEntryIdx, SynapseGroup, SynapseGroupIdx, SynapseRow, VTH_EXP,
    WEIGHT_EXP_OFFSET,
};

use chip::learning::{PesLearner, PesParams};

use crate::Outcome;

#[derive(Deserialize)]
struct Case {
    n_steps: u64,
    n_compartments: usize,
    blocks: Vec<Block>,
    inputs: Vec<Input>,
    stimulus: Stimulus,
    warnings: Warnings,
    expected: Expected,
}

#[derive(Deserialize)]
struct Block {
    label: String,
    n_compartments: usize,
    offset: usize,
    decay_u: Vec<i64>,
    decay_v: Vec<i64>,
    vth: Vec<i64>,
    vth_mant: Option<Vec<Option<i64>>>,
    bias: Vec<i64>,
    bias_mant: Option<Vec<Option<i64>>>,
    bias_exp: Option<Vec<Option<i64>>>,
    refract_delay: Vec<i64>,
    vmin: i64,
    vmax: i64,
    noise: Noise,
    synapses: Vec<Synapse>,
    axons: Vec<Axons>,
}

#[derive(Deserialize)]
struct Noise {
    enabled: Vec<bool>,
    exp: i64,
    mant_offset: i64,
    at_membrane: i64,
}

#[derive(Deserialize)]
struct Synapse {
    n_axons: usize,
    weights: Vec<Vec<Vec<i64>>>,
    indices: Vec<Vec<Vec<i64>>>,
    axon_to_weight_map: Option<Vec<i64>>,
    axon_compartment_bases: Option<Vec<i64>>,
    weight_exp: i64,
    #[serde(default)]
    real_weight_bits: Option<i64>,
    #[serde(default)]
    real_idx_bits: Option<i64>,
    #[serde(default)]
    compression: Option<i64>,
    #[serde(default)]
    delay_bits: Option<i64>,
    #[serde(default)]
    tag_bits: Option<i64>,
    #[serde(default)]
    shift_bits: Option<i64>,
    weight_mant: Option<Vec<Vec<Vec<i64>>>>,
    learning: Option<serde_json::Value>,
}

#[derive(Deserialize)]
struct Axons {
    target_block: usize,
    target_synapse: usize,
    compartment_map: Option<Vec<i64>>,
    compartment_atoms: Option<Vec<i64>>,
}

#[derive(Deserialize)]
struct Input {
    n_neurons: usize,
    axons: Vec<Axons>,
    spikes: Vec<(u64, Vec<usize>)>,
}

#[derive(Deserialize)]
struct Stimulus {
    noise_draws: Option<Vec<Vec<i64>>>,
    /// `[t-1][learning_index][error]`.
    #[serde(default)]
    pes_errors: Option<Vec<Vec<Vec<i64>>>>,
    /// `[t-1][array][k]`, uniform draws `k / 2^53` in call order.
    #[serde(default)]
    learn_draws: Option<Vec<Vec<Vec<u64>>>>,
}

#[derive(Deserialize)]
struct Warnings {
    #[serde(default)]
    emulator: Vec<String>,
}

#[derive(Deserialize)]
struct Checkpoint {
    step: u64,
    u: Vec<i64>,
    v: Vec<i64>,
    ref_count: Vec<i64>,
    /// Learning cases: `[learning_index][entry][atom][k]`.
    #[serde(default)]
    weights: Option<Vec<Vec<Vec<Vec<i64>>>>>,
    /// Learning cases: `[learning_index][axon]`.
    #[serde(default)]
    traces: Option<Vec<Vec<i64>>>,
}

#[derive(Deserialize)]
struct Expected {
    trace_compartments: Vec<usize>,
    u: Vec<Vec<i64>>,
    v: Vec<Vec<i64>>,
    spikes: Vec<Vec<usize>>,
    spike_count: Vec<i64>,
    checkpoints: Vec<Checkpoint>,
}

type Check<T> = Result<T, String>;

fn shown(x: Option<i64>) -> String {
    x.map_or_else(|| "nothing".to_owned(), |x| x.to_string())
}

/// Why building the image stopped: a mismatch (FAIL), or a part of the case that is not modelled.
enum Stop {
    Fail(String),
}

impl From<String> for Stop {
    fn from(s: String) -> Self {
        Stop::Fail(s)
    }
}

fn mismatch(
    place: impl std::fmt::Display,
    expected: impl std::fmt::Debug,
    got: impl std::fmt::Debug,
) -> String {
    format!("{place}: expected {expected:?}, got {got:?}")
}

fn int<T: TryFrom<i64>>(x: i64, what: impl FnOnce() -> String) -> Check<T> {
    T::try_from(x).map_err(|_| format!("{}: {x} does not fit its hardware field", what()))
}

/// The board nengo-loihi's emulator stands for: Loihi-1's chip, with the resource limits raised to
/// what the encodings hold (see the module doc).
fn emulator_board(n_blocks: usize) -> BoardSpec {
    let mut spec = BoardSpec::loihi1();
    spec.name = "nengo-loihi emulator".to_owned();
    let per_chip = spec.chip.cores_per_chip as usize;
    spec.n_chips = n_blocks.div_ceil(per_chip).max(1) as u32;
    let c = &mut spec.chip.core;
    c.max_compartments = chip::CoreLimits::MAX_COMPARTMENTS_ENCODABLE;
    c.max_input_axons = 1 << 24;
    c.max_output_axons = 1 << 24;
    c.max_synapse_bits = 1 << 40;
    c.max_compartment_configs = 1 << 16;
    c.max_thresholds = 1 << 16;
    c.max_synapse_configs = 1 << 16;
    c.refract_delay_min = 0;
    c.refract_delay_max = 255;
    c.bias_mant_max = 1 << 23;
    c.bias_exp_max = 23;
    spec
}

/// nengo-loihi's bias encoding: the smallest e >= 0 with |bias| <= 4095 * 2^e, then
/// `bias = mant << e`; `None` when that is inexact or e > 7.
fn loihi_bias_encoding(bias: i64) -> Option<(i64, i64)> {
    let mut e = 0;
    while bias.unsigned_abs() > 4095u64 << e {
        e += 1;
    }
    (e <= 7 && bias % (1i64 << e) == 0).then(|| (bias >> e, e))
}

fn compare_optional(place: &str, expected: &Option<Vec<Option<i64>>>, got: &[Option<i64>]) -> Check<()> {
    let Some(expected) = expected else { return Ok(()) };
    if expected.len() != got.len() {
        return Err(mismatch(format!("{place} length"), expected.len(), got.len()));
    }
    for (i, (e, g)) in expected.iter().zip(got).enumerate() {
        if e != g {
            return Err(mismatch(format!("{place}[{i}]"), e, g));
        }
    }
    Ok(())
}

/// One PES learning synapse, run on the host beside the board as nengo-loihi's emulator does.
struct PesSynapse {
    learner: PesLearner,
    slot: CoreSlot,
    /// The core's input axon of this synapse's axon 0.
    first_axon: usize,
    n_axons: usize,
    /// The core's synapse entry of this synapse's weight entry 0 (one entry per axon).
    first_entry: usize,
    /// `[entry][atom][k]` integer weights as the emulator holds them.
    weights: Vec<Vec<Vec<i64>>>,
    real_weight_exp: i32,
}

struct Built {
    pes: Vec<PesSynapse>,
    board: Board,
    inputs_by_step: Vec<Vec<HostSourceIdx>>,
    /// global compartment index -> (core slot, local index)
    locate: Vec<(CoreSlot, usize)>,
    noisy: bool,
}

fn build(case: &Case) -> Result<Built, Stop> {
    check_sizes(case).map_err(Stop::Fail)?;
    build_image(case).map_err(Stop::Fail)
}

/// Most steps a case may ask for. FORMAT.md sets no bound; a case is a recording, and one step's
/// u, v and spike rows take at least a few bytes each, so no real case comes near this.
const MAX_CASE_STEPS: u64 = 1 << 24;

/// Most host spike sources (input neurons, summed over the inputs) a case may ask for: the input
/// axons the emulator board gives a core ([`emulator_board`]).
const MAX_CASE_INPUT_NEURONS: usize = 1 << 24;

/// The sizes a case states, checked against its own recorded arrays and the limits above before
/// anything is allocated from them: a hostile `n_steps` or `n_compartments` of 10^12 is a FAIL
/// naming the limit, not an out-of-memory abort.
fn check_sizes(case: &Case) -> Check<()> {
    if case.n_steps > MAX_CASE_STEPS {
        return Err(format!(
            "n_steps = {} is over this checker's limit of {MAX_CASE_STEPS} steps",
            case.n_steps
        ));
    }
    let steps = case.n_steps as usize;
    let e = &case.expected;
    for (name, len) in [("u", e.u.len()), ("v", e.v.len()), ("spikes", e.spikes.len())] {
        if len != steps {
            return Err(mismatch(
                format!("expected.{name} length (one row per step of n_steps)"),
                steps,
                len,
            ));
        }
    }
    let per_core = chip::CoreLimits::MAX_COMPARTMENTS_ENCODABLE as usize;
    let mut stated = 0usize;
    for (bi, b) in case.blocks.iter().enumerate() {
        if b.n_compartments > per_core {
            return Err(format!(
                "block {bi} ({}) n_compartments = {} is over the limit of {per_core} compartments a core can encode",
                b.label, b.n_compartments
            ));
        }
        stated = stated.saturating_add(b.n_compartments);
    }
    let limit = case.blocks.len().saturating_mul(per_core);
    if case.n_compartments > limit {
        return Err(format!(
            "n_compartments = {} is over the limit of {limit} ({} blocks of at most {per_core} compartments)",
            case.n_compartments,
            case.blocks.len()
        ));
    }
    if case.n_compartments != stated {
        return Err(mismatch(
            "n_compartments (the sum of the blocks' n_compartments)",
            stated,
            case.n_compartments,
        ));
    }
    let mut input_neurons = 0usize;
    for (ii, input) in case.inputs.iter().enumerate() {
        input_neurons = input_neurons.saturating_add(input.n_neurons);
        if input_neurons > MAX_CASE_INPUT_NEURONS {
            return Err(format!(
                "input {ii} n_neurons = {} brings the inputs over this checker's limit of {MAX_CASE_INPUT_NEURONS} input neurons",
                input.n_neurons
            ));
        }
    }
    Ok(())
}

fn pes_params(place: &str, s: &Synapse, l: &serde_json::Value) -> Check<(PesParams, usize)> {
    let int_of = |key: &str| -> Check<i64> {
        l.get(key)
            .and_then(serde_json::Value::as_i64)
            .ok_or_else(|| format!("{place} learning.{key} is not an integer"))
    };
    let float_of = |key: &str| -> Check<f64> {
        l.get(key)
            .and_then(serde_json::Value::as_f64)
            .ok_or_else(|| format!("{place} learning.{key} is not a number"))
    };
    let small = |key: &str| -> Check<i32> { int(int_of(key)?, || format!("{place} learning.{key}")) };
    let shift_bits = match s.shift_bits {
        Some(b) => int(b, || format!("{place} shift_bits"))?,
        None => return Err(format!("{place}: a learning synapse needs shift_bits")),
    };
    let params = PesParams {
        train_epoch: int(int_of("train_epoch")?, || format!("{place} learning.train_epoch"))?,
        learn_epoch: int(int_of("learn_epoch")?, || format!("{place} learning.learn_epoch"))?,
        trace_decay: float_of("trace_decay")?,
        tracing_mag: float_of("tracing_mag")?,
        lr_int: int_of("lr_int")?,
        lr_exp: small("lr_exp")?,
        real_weight_exp: small("real_weight_exp")?,
        learn_frac: small("learn_frac")?,
        overflow_bits: small("overflow_bits")?,
        shift_bits,
        n_errors: int(int_of("n_errors")?, || format!("{place} learning.n_errors"))?,
    };
    let index = int(int_of("learning_index")?, || format!("{place} learning.learning_index"))?;
    Ok((params, index))
}

fn build_image(case: &Case) -> Check<Built> {
    let spec = emulator_board(case.blocks.len());
    let per_chip = spec.chip.cores_per_chip as usize;
    let address = |b: usize| CoreAddress::new((b / per_chip) as u32, (b % per_chip) as u32);
    // First input axon of every synapse group, per block.
    let mut axon_offsets: Vec<Vec<usize>> = Vec::new();
    for b in &case.blocks {
        let mut offs = Vec::new();
        let mut next = 0;
        for s in &b.synapses {
            offs.push(next);
            next += s.n_axons;
        }
        axon_offsets.push(offs);
    }
    let target_of = |place: &str, g: &Axons, i: usize| -> Check<Option<AxonTarget>> {
        let ax = match &g.compartment_map {
            None => i as i64,
            Some(m) => *m.get(i).ok_or_else(|| format!("{place}: compartment_map has no entry {i}"))?,
        };
        if ax < 0 {
            return Ok(None);
        }
        let atom = match &g.compartment_atoms {
            None => 0,
            Some(m) => *m.get(i).ok_or_else(|| format!("{place}: compartment_atoms has no entry {i}"))?,
        };
        let block =
            case.blocks.get(g.target_block).ok_or_else(|| format!("{place}: no block {}", g.target_block))?;
        let syn = block.synapses.get(g.target_synapse).ok_or_else(|| {
            format!("{place}: block {} has no synapse {}", g.target_block, g.target_synapse)
        })?;
        if ax as usize >= syn.n_axons {
            return Err(format!("{place}: axon {ax} >= n_axons {}", syn.n_axons));
        }
        Ok(Some(AxonTarget {
            core: address(g.target_block),
            axon: AxonIdx((axon_offsets[g.target_block][g.target_synapse] + ax as usize) as u32),
            atom: int(atom, || format!("{place}: atom"))?,
        }))
    };

    let mut image = BoardImage::default();
    let mut pes: Vec<(usize, PesSynapse)> = Vec::new();
    let mut locate = Vec::with_capacity(case.n_compartments);
    let mut noisy = false;
    let mut next_offset = 0;
    for (bi, b) in case.blocks.iter().enumerate() {
        let place = format!("block {bi} ({})", b.label);
        let n = b.n_compartments;
        if b.offset != next_offset {
            return Err(mismatch(format!("{place} offset"), next_offset, b.offset));
        }
        next_offset += n;
        for (name, len) in [
            ("decay_u", b.decay_u.len()),
            ("decay_v", b.decay_v.len()),
            ("vth", b.vth.len()),
            ("bias", b.bias.len()),
            ("refract_delay", b.refract_delay.len()),
            ("noise.enabled", b.noise.enabled.len()),
        ] {
            if len != n {
                return Err(mismatch(format!("{place} {name} length"), n, len));
            }
        }
        let mut core = CoreImage::new(address(bi));
        core.vmin = int(b.vmin, || format!("{place} vmin"))?;
        core.vmax = int(b.vmax, || format!("{place} vmax"))?;
        core.noise = CoreNoise {
            exp: int(b.noise.exp, || format!("{place} noise exp"))?,
            mant_offset: int(b.noise.mant_offset, || format!("{place} noise mant_offset"))?,
            at_membrane: b.noise.at_membrane != 0,
        };
        let mut vth_mants = Vec::with_capacity(n);
        let mut bias_mants = Vec::with_capacity(n);
        let mut bias_exps = Vec::with_capacity(n);
        for i in 0..n {
            let vth = b.vth[i];
            let vth_mant = vth >> VTH_EXP;
            if vth_mant << VTH_EXP != vth {
                return Err(format!("{place} vth[{i}] = {vth} is not a multiple of 2^{VTH_EXP}"));
            }
            vth_mants.push(Some(vth_mant));
            let enc = loihi_bias_encoding(b.bias[i]);
            bias_mants.push(enc.map(|e| e.0));
            bias_exps.push(enc.map(|e| e.1));
            // Values nengo-loihi cannot encode still run in its emulator: use the exact shift.
            let (bm, be) = enc.unwrap_or_else(|| {
                let tz = if b.bias[i] == 0 { 0 } else { b.bias[i].trailing_zeros().min(23) as i64 };
                (b.bias[i] >> tz, tz)
            });
            core.push_compartment(CompartmentParams {
                decay_u: int(b.decay_u[i], || format!("{place} decay_u[{i}]"))?,
                decay_v: int(b.decay_v[i], || format!("{place} decay_v[{i}]"))?,
                vth_mant: int(vth_mant, || format!("{place} vth_mant[{i}]"))?,
                bias_mant: int(bm, || format!("{place} bias[{i}]"))?,
                bias_exp: int(be, || format!("{place} bias[{i}]"))?,
                refract_delay: int(b.refract_delay[i], || format!("{place} refract_delay[{i}]"))?,
                noise_enabled: b.noise.enabled[i],
            });
            noisy |= b.noise.enabled[i];
            locate.push((CoreSlot(bi as u32), i));
        }
        compare_optional(&format!("{place} vth_mant"), &b.vth_mant, &vth_mants)?;
        compare_optional(&format!("{place} bias_mant"), &b.bias_mant, &bias_mants)?;
        compare_optional(&format!("{place} bias_exp"), &b.bias_exp, &bias_exps)?;

        for (si, s) in b.synapses.iter().enumerate() {
            let place = format!("{place} synapse {si}");
            let group = SynapseGroupIdx(core.synapse_groups.len() as u32);
            let dense = s.compression.unwrap_or(3) != 0;
            core.synapse_groups.push(SynapseGroup {
                weight_exp: int(s.weight_exp, || format!("{place} weight_exp"))?,
                weight_bits: int(s.real_weight_bits.unwrap_or(8), || format!("{place} real_weight_bits"))?,
                index_bits: if dense {
                    0
                } else {
                    int(s.real_idx_bits.unwrap_or(0), || format!("{place} real_idx_bits"))?
                },
                delay_bits: int(s.delay_bits.unwrap_or(0), || format!("{place} delay_bits"))?,
                tag_bits: int(s.tag_bits.unwrap_or(0), || format!("{place} tag_bits"))?,
                learning_profile: None,
                plastic: false,
            });
            let shift = WEIGHT_EXP_OFFSET as i64 + s.weight_exp;
            if !(0..=62).contains(&shift) {
                return Err(format!("{place}: weight_exp {} gives shift {shift}", s.weight_exp));
            }
            if s.indices.len() != s.weights.len() {
                return Err(mismatch(format!("{place} indices entries"), s.weights.len(), s.indices.len()));
            }
            let first_entry = core.synapse_entries.len();
            if let Some(l) = &s.learning {
                let (params, index) = pes_params(&place, s, l)?;
                if s.axon_to_weight_map.is_some() || s.weights.len() != s.n_axons {
                    return Err(format!("{place}: a PES synapse needs one weight entry per axon"));
                }
                let learner = PesLearner::new(params, s.n_axons).map_err(|e| format!("{place}: {e}"))?;
                pes.push((
                    index,
                    PesSynapse {
                        learner,
                        slot: CoreSlot(bi as u32),
                        first_axon: core.input_axons.len(),
                        n_axons: s.n_axons,
                        first_entry,
                        weights: s.weights.clone(),
                        real_weight_exp: params.real_weight_exp,
                    },
                ));
            }
            let mut mants = Vec::with_capacity(s.weights.len());
            for (w, (wrows, irows)) in s.weights.iter().zip(&s.indices).enumerate() {
                let mut entry = SynapseEntry { group, rows: Vec::new() };
                let mut entry_mants = Vec::new();
                if wrows.len() != irows.len() {
                    return Err(mismatch(
                        format!("{place} weight entry {w} atoms"),
                        wrows.len(),
                        irows.len(),
                    ));
                }
                for (atom, (ws, is)) in wrows.iter().zip(irows).enumerate() {
                    if ws.len() != is.len() {
                        return Err(mismatch(
                            format!("{place} entry {w} atom {atom} targets"),
                            ws.len(),
                            is.len(),
                        ));
                    }
                    let mut row = SynapseRow::default();
                    for (k, (&wt, &ix)) in ws.iter().zip(is).enumerate() {
                        let mant = wt >> shift;
                        if mant << shift != wt {
                            return Err(format!(
                                "{place} weights[{w}][{atom}][{k}] = {wt} is not a multiple of 2^(6 + weight_exp)"
                            ));
                        }
                        row.weight_mant.push(int(mant, || format!("{place} weights[{w}][{atom}][{k}]"))?);
                        row.targets.push(int(ix, || format!("{place} indices[{w}][{atom}][{k}]"))?);
                    }
                    entry_mants.push(row.weight_mant.iter().map(|&m| m as i64).collect::<Vec<_>>());
                    entry.rows.push(row);
                }
                mants.push(entry_mants);
                core.synapse_entries.push(entry);
            }
            if let Some(expected) = &s.weight_mant {
                if expected != &mants {
                    return Err(mismatch(
                        format!("{place} weight_mant"),
                        "the recorded mantissas",
                        "different ones",
                    ));
                }
            }
            for a in 0..s.n_axons {
                let w = match &s.axon_to_weight_map {
                    None => a as i64,
                    Some(m) => {
                        *m.get(a).ok_or_else(|| format!("{place}: axon_to_weight_map has no entry {a}"))?
                    }
                };
                if w < 0 || w as usize >= s.weights.len() {
                    return Err(format!("{place}: axon {a} uses weight entry {w} of {}", s.weights.len()));
                }
                let base = match &s.axon_compartment_bases {
                    None => 0,
                    Some(m) => *m
                        .get(a)
                        .ok_or_else(|| format!("{place}: axon_compartment_bases has no entry {a}"))?,
                };
                core.input_axons.push(InputAxon {
                    entry: SynapseEntryIdx((first_entry + w as usize) as u32),
                    compartment_base: int(base.max(-1), || format!("{place} base {a}"))?,
                });
            }
        }
        for (gi, g) in b.axons.iter().enumerate() {
            for i in 0..n {
                if let Some(t) = target_of(&format!("{place} axons {gi} source {i}"), g, i)? {
                    core.output_axons[i].push(t);
                }
            }
        }
        image.cores.push(core);
    }
    if next_offset != case.n_compartments {
        return Err(mismatch("n_compartments", case.n_compartments, next_offset));
    }

    let mut inputs_by_step: Vec<Vec<HostSourceIdx>> = vec![Vec::new(); case.n_steps as usize + 1];
    for (ii, input) in case.inputs.iter().enumerate() {
        let first = image.host_sources.len();
        for i in 0..input.n_neurons {
            let mut src = HostSource::default();
            for (gi, g) in input.axons.iter().enumerate() {
                if let Some(t) = target_of(&format!("input {ii} axons {gi} source {i}"), g, i)? {
                    src.destinations.push(t);
                }
            }
            image.host_sources.push(src);
        }
        for (t, sources) in &input.spikes {
            for &s in sources {
                if s >= input.n_neurons {
                    return Err(format!(
                        "input {ii} spikes at step {t}: source {s} >= n_neurons {}",
                        input.n_neurons
                    ));
                }
                // Listed at t: delivered during step t + 1 (never, if that is past the end).
                let delivered = usize::try_from(*t).ok().and_then(|t| t.checked_add(1));
                if let Some(list) = delivered.and_then(|t| inputs_by_step.get_mut(t)) {
                    list.push(HostSourceIdx((first + s) as u32));
                }
            }
        }
    }
    let options = BoardOptions { host_input_timing: HostInputTiming::SameStep, ..BoardOptions::default() };
    let board = Board::new(&spec, image, options).map_err(|e| format!("building the chip image: {e}"))?;
    pes.sort_by_key(|(index, _)| *index);
    for (k, (index, _)) in pes.iter().enumerate() {
        if *index != k {
            return Err(format!(
                "learning_index values are not 0..{}: found {index} at position {k}",
                pes.len()
            ));
        }
    }
    let pes = pes.into_iter().map(|(_, p)| p).collect();
    Ok(Built { board, inputs_by_step, locate, noisy, pes })
}

fn run(case: &Case, built: &mut Built) -> Check<Vec<String>> {
    let e = &case.expected;
    let steps = case.n_steps as usize;
    for (name, len) in [("u", e.u.len()), ("v", e.v.len()), ("spikes", e.spikes.len())] {
        if len != steps {
            return Err(mismatch(format!("expected.{name} length"), steps, len));
        }
    }
    let draws = match (&case.stimulus.noise_draws, built.noisy) {
        (Some(d), true) => Some(d),
        (None, true) => return Err("noise is enabled but stimulus.noise_draws is null".to_owned()),
        _ => None,
    };
    for &g in &e.trace_compartments {
        if g >= built.locate.len() {
            return Err(format!("trace_compartments names compartment {g} of {}", built.locate.len()));
        }
    }
    let n_blocks = case.blocks.len();
    let mut spike_count = vec![0i64; case.n_compartments];
    let mut block_offsets = Vec::with_capacity(n_blocks);
    for b in &case.blocks {
        block_offsets.push(b.offset);
    }
    let mut hi = HostInputs::default();
    let mut checkpoints = e.checkpoints.iter().peekable();
    let mut n_checkpoints = 0;
    for t in 1..=steps {
        hi.clear();
        hi.source_spikes.extend_from_slice(&built.inputs_by_step[t]);
        if let Some(d) = draws {
            let row = d.get(t - 1).ok_or_else(|| format!("stimulus.noise_draws has no step {t}"))?;
            if row.len() != case.n_compartments {
                return Err(mismatch(
                    format!("stimulus.noise_draws[{}] length", t - 1),
                    case.n_compartments,
                    row.len(),
                ));
            }
            for (bi, b) in case.blocks.iter().enumerate() {
                let slice = &row[b.offset..b.offset + b.n_compartments];
                let draws = slice
                    .iter()
                    .map(|&x| int::<i32>(x, || format!("noise draw at step {t}")))
                    .collect::<Check<Vec<_>>>()?;
                hi.noise_draws.push(NoiseDraws { core: CoreSlot(bi as u32), draws });
            }
        }
        built.board.step(&hi).map_err(|err| format!("step {t}: {err}"))?;
        if !built.pes.is_empty() {
            pes_step(case, built, t)?;
        }
        let board = &built.board;
        let state = |g: usize| {
            let (slot, i) = built.locate[g];
            let s = board.core_state(slot).expect("every block has a core");
            (s.u[i] as i64, s.v[i] as i64, s.refractory[i] as i64)
        };
        for (j, &g) in e.trace_compartments.iter().enumerate() {
            let (u, v, _) = state(g);
            let eu = e.u[t - 1].get(j).copied();
            if eu != Some(u) {
                return Err(format!("step {t} u[{g}]: expected {}, got {u}", shown(eu)));
            }
            let ev = e.v[t - 1].get(j).copied();
            if ev != Some(v) {
                return Err(format!("step {t} v[{g}]: expected {}, got {v}", shown(ev)));
            }
        }
        let mut spiked = Vec::new();
        for bi in 0..n_blocks {
            let s = board.core_state(CoreSlot(bi as u32)).expect("every block has a core");
            spiked.extend(s.spiked.iter().map(|c| block_offsets[bi] + c.index()));
        }
        spiked.sort_unstable();
        if spiked != e.spikes[t - 1] {
            return Err(mismatch(format!("step {t} spikes"), &e.spikes[t - 1], spiked));
        }
        for &g in &spiked {
            spike_count[g] += 1;
        }
        while let Some(cp) = checkpoints.next_if(|cp| cp.step == t as u64) {
            n_checkpoints += 1;
            compare_pes_checkpoint(built, cp, t)?;
            for (name, values) in [("u", &cp.u), ("v", &cp.v), ("ref_count", &cp.ref_count)] {
                if values.len() != case.n_compartments {
                    return Err(mismatch(
                        format!("checkpoint {t} {name} length"),
                        case.n_compartments,
                        values.len(),
                    ));
                }
                for (g, &x) in values.iter().enumerate() {
                    let (u, v, r) = state(g);
                    let got = match name {
                        "u" => u,
                        "v" => v,
                        _ => r,
                    };
                    if got != x {
                        return Err(mismatch(format!("checkpoint step {t} {name}[{g}]"), x, got));
                    }
                }
            }
        }
    }
    if let Some(cp) = checkpoints.next() {
        return Err(format!("checkpoint at step {} is past the last step {steps} or out of order", cp.step));
    }
    if spike_count != e.spike_count {
        let g = (0..spike_count.len().max(e.spike_count.len()))
            .find(|&g| spike_count.get(g) != e.spike_count.get(g))
            .unwrap_or(0);
        return Err(format!(
            "spike_count[{g}]: expected {}, got {}",
            shown(e.spike_count.get(g).copied()),
            shown(spike_count.get(g).copied())
        ));
    }
    let totals = built.board.total_counters();
    for (warning, count) in [
        ("Overflow in q0", totals.overflow_q),
        ("Overflow in current", totals.overflow_u),
        ("Overflow in u2", totals.overflow_u2),
    ] {
        let warned = case.warnings.emulator.iter().any(|w| w == warning);
        if warned != (count > 0) {
            return Err(mismatch(
                format!("overflow counter for \"{warning}\""),
                if warned { "non-zero (warned)" } else { "0 (not warned)" },
                count,
            ));
        }
    }
    let mut parts = vec!["dynamics".to_owned()];
    if n_checkpoints > 0 {
        parts.push("checkpoints".to_owned());
    }
    Ok(parts)
}

/// Step 3 for every PES synapse (FORMAT.md): the step's axon hits, then the trace and weight
/// updates from the recorded errors and draws; the new weights reach the board for step t + 1.
fn pes_step(case: &Case, built: &mut Built, t: usize) -> Check<()> {
    let errors_at = case.stimulus.pes_errors.as_ref().and_then(|e| e.get(t - 1));
    let draws_at = case.stimulus.learn_draws.as_ref().and_then(|d| d.get(t - 1));
    // Draw arrays in call order: the trace arrays of every synapse whose trace updates, then the
    // weight arrays (one per entry) of every synapse whose weights update.
    #[allow(clippy::manual_is_multiple_of)] // is_multiple_of is newer than the workspace's rust-version
    let updates = |p: &PesSynapse| {
        let params = p.learner.params();
        (t as u32 % params.train_epoch == 0, t as u32 % params.learn_epoch == 0)
    };
    let empty = Vec::new();
    let arrays = draws_at.unwrap_or(&empty);
    let mut next_array = 0usize;
    let mut trace_arrays = Vec::with_capacity(built.pes.len());
    for p in &built.pes {
        let (traces, _) = updates(p);
        trace_arrays.push(if traces {
            next_array += 1;
            Some(next_array - 1)
        } else {
            None
        });
    }
    let mut weight_arrays = Vec::with_capacity(built.pes.len());
    for p in &built.pes {
        let (_, learns) = updates(p);
        weight_arrays.push(if learns {
            next_array += p.weights.len();
            Some(next_array - p.weights.len())
        } else {
            None
        });
    }
    if next_array != arrays.len() {
        return Err(mismatch(format!("stimulus.learn_draws[{}] arrays", t - 1), next_array, arrays.len()));
    }
    for (index, p) in built.pes.iter_mut().enumerate() {
        let state =
            built.board.core_state(p.slot).ok_or_else(|| "a PES synapse's core is missing".to_owned())?;
        for spike in state.input_spikes {
            let a = spike.axon.index();
            if a >= p.first_axon && a < p.first_axon + p.n_axons {
                p.learner.record_axon_hit(a - p.first_axon).map_err(|e| format!("step {t}: {e}"))?;
            }
        }
        let (traces, learns) = updates(p);
        let mut draws: Vec<f64> = Vec::new();
        if let (true, Some(k)) = (traces, trace_arrays[index]) {
            draws.extend(arrays[k].iter().map(|&x| x as f64 / 2f64.powi(53)));
        }
        if let (true, Some(k)) = (learns, weight_arrays[index]) {
            for array in &arrays[k..k + p.weights.len()] {
                draws.extend(array.iter().map(|&x| x as f64 / 2f64.powi(53)));
            }
        }
        let errors: Vec<i32> = match errors_at.and_then(|e| e.get(index)) {
            Some(e) => e
                .iter()
                .map(|&x| int::<i32>(x, || format!("pes_errors at step {t}")))
                .collect::<Check<_>>()?,
            None if learns => {
                return Err(format!("stimulus.pes_errors has no step {t} for learning synapse {index}"))
            }
            None => Vec::new(),
        };
        let mut rows: Vec<&mut [i64]> = p
            .weights
            .iter_mut()
            .map(|entry| entry.first_mut().map(|r| &mut r[..]).unwrap_or(&mut []))
            .collect();
        let mut used = 0usize;
        let mut short = false;
        let mut uniform = || match draws.get(used) {
            Some(&x) => {
                used += 1;
                x
            }
            None => {
                short = true;
                0.0
            }
        };
        p.learner.end_step(&errors, &mut rows, &mut uniform).map_err(|e| format!("step {t}: {e}"))?;
        if short || used != draws.len() {
            return Err(format!(
                "step {t}: learning synapse {index} used {used} of {} recorded draws",
                draws.len()
            ));
        }
        if learns {
            for (e, entry) in p.weights.iter().enumerate() {
                for (atom, row) in entry.iter().enumerate() {
                    for (k, &w) in row.iter().enumerate() {
                        let mant = w >> p.real_weight_exp;
                        let mant = int::<i16>(mant, || format!("step {t}: learned weight {w}"))?;
                        built
                            .board
                            .set_synapse_weight(
                                p.slot,
                                SynapseEntryIdx((p.first_entry + e) as u32),
                                atom as u16,
                                k,
                                mant,
                            )
                            .map_err(|err| format!("step {t}: writing a learned weight: {err}"))?;
                    }
                }
            }
        }
    }
    Ok(())
}

fn compare_pes_checkpoint(built: &Built, cp: &Checkpoint, t: usize) -> Check<()> {
    if let Some(weights) = &cp.weights {
        if weights.len() != built.pes.len() {
            return Err(mismatch(
                format!("checkpoint step {t} weights length"),
                built.pes.len(),
                weights.len(),
            ));
        }
        for (index, (expected, p)) in weights.iter().zip(&built.pes).enumerate() {
            if expected != &p.weights {
                let at = expected
                    .iter()
                    .zip(&p.weights)
                    .enumerate()
                    .find(|(_, (a, b))| a != b)
                    .map_or(0, |(e, _)| e);
                return Err(mismatch(
                    format!("checkpoint step {t} weights[{index}][{at}]"),
                    format!("{:?}", expected.get(at)),
                    format!("{:?}", p.weights.get(at)),
                ));
            }
        }
    }
    if let Some(traces) = &cp.traces {
        if traces.len() != built.pes.len() {
            return Err(mismatch(
                format!("checkpoint step {t} traces length"),
                built.pes.len(),
                traces.len(),
            ));
        }
        for (index, (expected, p)) in traces.iter().zip(&built.pes).enumerate() {
            if expected[..] != p.learner.traces()[..] {
                return Err(mismatch(
                    format!("checkpoint step {t} traces[{index}]"),
                    format!("{expected:?}"),
                    format!("{:?}", p.learner.traces()),
                ));
            }
        }
    }
    Ok(())
}

pub(crate) fn check(name: &str, text: &str) -> Outcome {
    let case: Case = match serde_json::from_str(text) {
        Ok(c) => c,
        Err(e) => return Outcome::fail(name, format!("line {} column {}: {e}", e.line(), e.column())),
    };
    let mut parts = match build(&case) {
        Err(Stop::Fail(e)) => return Outcome::fail(name, e),
        Ok(mut built) => match run(&case, &mut built) {
            Ok(parts) => parts,
            Err(e) => return Outcome::fail(name, e),
        },
    };
    for (part, result) in crate::nengo_loihi_compiler::check_parts(text) {
        match result {
            Ok(()) => parts.push(part.to_owned()),
            Err(e) => return Outcome::fail(name, format!("{part}: {e}")),
        }
    }
    Outcome::pass(name, parts)
}
