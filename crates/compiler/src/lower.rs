//! Network IR to blocks (nengo-loihi's builder step): one block per population, one synapse group
//! per incoming connection, one axon group per outgoing connection; inputs keep their axons and
//! occupy no core.

// Negated comparisons are deliberate: they also reject NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use std::collections::HashMap;

use serde::{Deserialize, Serialize};

use crate::block::{
    idx_bits_for, Axon, Block, BlockIdx, Compartments, FloatBlock, FloatLearning, PopType, SynapseFormat,
    SynapseGroup, SynapseTarget, WeightEntry, COMPRESSION_DENSE, DEFAULT_N_SYNAPSES, DEFAULT_WEIGHT_BITS,
};
use crate::discretize::{configure_compartments, NeuronKind, PES_LEARN_EPOCH};
use crate::network::{Connection, InputKind, Network, Neuron, PerNeuron, Weights};

/// nengo-loihi scales PES errors by this before sending them as integers.
pub const PES_ERROR_SCALE: f64 = 100.0;
/// nengo-loihi's PES weight exponent.
pub const PES_WGT_EXP: i32 = 4;
/// nengo's default PES learning rate and pre-synaptic filter.
const PES_DEFAULT_LEARNING_RATE: f64 = 1e-4;
const PES_DEFAULT_PRE_TAU: f64 = 0.005;

/// A block before discretization: float parameters, or chip integers given directly.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ModelBlock {
    Float(FloatBlock),
    Fixed(Block),
}

impl ModelBlock {
    pub fn label(&self) -> &str {
        match self {
            ModelBlock::Float(b) => &b.label,
            ModelBlock::Fixed(b) => &b.label,
        }
    }
    pub fn n_compartments(&self) -> usize {
        match self {
            ModelBlock::Float(b) => b.compartments.len(),
            ModelBlock::Fixed(b) => b.compartments.len(),
        }
    }
    pub fn axons(&self) -> &[Axon] {
        match self {
            ModelBlock::Float(b) => &b.axons,
            ModelBlock::Fixed(b) => &b.axons,
        }
    }
    pub fn axons_mut(&mut self) -> &mut Vec<Axon> {
        match self {
            ModelBlock::Float(b) => &mut b.axons,
            ModelBlock::Fixed(b) => &mut b.axons,
        }
    }
}

/// How an input produces spikes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum InputSchedule {
    Spikes(Vec<(u64, Vec<usize>)>),
    Regular { period: u64, phase: u64 },
    Host,
}

impl InputSchedule {
    /// The sources that fire at step `t` (1-based).
    pub fn sources_at(&self, t: u64, n_sources: usize) -> Vec<usize> {
        match self {
            InputSchedule::Spikes(list) => {
                list.iter().filter(|(s, _)| *s == t).flat_map(|(_, v)| v.iter().copied()).collect()
            }
            InputSchedule::Regular { period, phase } => {
                if *period > 0 && t >= *phase && (t - phase).is_multiple_of(*period) {
                    (0..n_sources).collect()
                } else {
                    Vec::new()
                }
            }
            InputSchedule::Host => Vec::new(),
        }
    }
}

/// A spike input of the model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelInput {
    pub label: String,
    pub n_sources: usize,
    pub axons: Vec<Axon>,
    pub schedule: InputSchedule,
}

/// A time-limited current into a population, in its float bias units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepCurrent {
    pub label: String,
    pub population: usize,
    pub amplitude: f64,
    pub start: u64,
    pub stop: Option<u64>,
}

/// Where a model block came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct BlockOrigin {
    pub population: usize,
    /// The population's neurons `start..stop` (all of them unless split).
    pub start: usize,
    pub stop: usize,
}

/// The network as blocks and inputs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Model {
    pub dt: f64,
    pub blocks: Vec<ModelBlock>,
    pub origins: Vec<BlockOrigin>,
    pub inputs: Vec<ModelInput>,
    pub step_currents: Vec<StepCurrent>,
    pub warnings: Vec<String>,
}

/// A network that cannot be lowered, naming the object.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{object}: {message}")]
pub struct LowerError {
    pub object: String,
    pub message: String,
}

fn lower_err(object: impl Into<String>, message: impl Into<String>) -> LowerError {
    LowerError { object: object.into(), message: message.into() }
}

enum Source {
    Population(usize),
    Input(usize),
}

/// The synapse format nengo-loihi gives a weight matrix.
pub fn matrix_format<W, L>(group: &SynapseGroup<W, L>, delay: u8) -> Option<SynapseFormat> {
    Some(SynapseFormat {
        weight_exp: 0,
        weight_bits: DEFAULT_WEIGHT_BITS,
        fanout_type: 1,
        compression: COMPRESSION_DENSE,
        idx_bits: idx_bits_for(group.max_index())?,
        n_synapses: DEFAULT_N_SYNAPSES,
        delay_bits: if delay == 0 {
            0
        } else {
            (u32::from(delay) + 1).next_power_of_two().trailing_zeros() as u8
        },
        tag_bits: 0,
    })
}

/// Parses `"pes"` or `"pes(learning_rate=..., pre_tau=...)"`; `None` if the rule is not PES.
fn parse_pes(rule: &str) -> Option<Result<(f64, f64), String>> {
    let r = rule.trim();
    let rest = r.strip_prefix("pes")?;
    let rest = rest.trim();
    let mut lr = PES_DEFAULT_LEARNING_RATE;
    let mut pre_tau = PES_DEFAULT_PRE_TAU;
    if rest.is_empty() {
        return Some(Ok((lr, pre_tau)));
    }
    let Some(inner) = rest.strip_prefix('(').and_then(|s| s.strip_suffix(')')) else {
        return Some(Err(format!(
            "cannot read PES parameters from `{rule}`: write pes(learning_rate=X, pre_tau=Y)"
        )));
    };
    for part in inner.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let Some((k, v)) = part.split_once('=') else {
            return Some(Err(format!("PES parameter `{part}` is not `name=value`")));
        };
        let Ok(value) = v.trim().parse::<f64>() else {
            return Some(Err(format!("PES parameter `{part}`: `{}` is not a number", v.trim())));
        };
        match k.trim() {
            "learning_rate" => lr = value,
            "pre_tau" => pre_tau = value,
            other => {
                return Some(Err(format!("unknown PES parameter `{other}` (known: learning_rate, pre_tau)")))
            }
        }
    }
    Some(Ok((lr, pre_tau)))
}

/// Largest `vmin_exp` of a raw population: `vmin = -(2^vmin_exp) + 1` must fit the 32-bit voltage
/// clamp register the chip encodes (`chip::voltage_range_encodable`).
pub const RAW_VMIN_EXP_MAX: u8 = 31;
/// Largest `vmax_exp` of a raw population: `vmax = 2^(9 + 2 vmax_exp) - 1` has a 3-bit exponent.
pub const RAW_VMAX_EXP_MAX: u8 = 7;
/// `vmax = 2^(VMAX_EXP_BASE + 2 vmax_exp) - 1`.
const VMAX_EXP_BASE: u32 = 9;

/// The range checks of a raw population's fields that are fixed by the chip's register widths
/// (the others depend on the chip config: [`check_network_limits`]). Without them a raw population
/// would lower to an image the chip refuses.
fn check_raw_encoding(label: &str, r: &crate::network::RawCompartments) -> Result<(), LowerError> {
    let obj = || format!("population '{label}'");
    let decay_max = chip::DECAY_MAX;
    for (field, value) in [("decay_u", r.decay_u), ("decay_v", r.decay_v)] {
        if value > decay_max {
            return Err(lower_err(
                obj(),
                format!("{field} = {value} is out of range: allowed 0..={decay_max}"),
            ));
        }
    }
    if r.vmin_exp > RAW_VMIN_EXP_MAX {
        return Err(lower_err(
            obj(),
            format!("vmin_exp = {} is out of range: allowed 0..={RAW_VMIN_EXP_MAX}", r.vmin_exp),
        ));
    }
    if r.vmax_exp > RAW_VMAX_EXP_MAX {
        return Err(lower_err(
            obj(),
            format!("vmax_exp = {} is out of range: allowed 0..={RAW_VMAX_EXP_MAX}", r.vmax_exp),
        ));
    }
    Ok(())
}

/// The range checks of a network against the chip config's per-core limits, naming the object:
/// a raw population's fields (threshold and bias mantissas, bias exponent, refractory delay) and
/// every connection's synaptic delay.
pub fn check_network_limits(net: &Network, limits: &chip::CoreLimits) -> Result<(), LowerError> {
    for c in &net.connections {
        if u32::from(c.delay) > limits.max_synaptic_delay {
            return Err(lower_err(
                format!("connection '{}'", c.label()),
                format!(
                    "delay = {} steps is out of range: allowed 0..={}",
                    c.delay, limits.max_synaptic_delay
                ),
            ));
        }
    }
    for p in &net.populations {
        let Neuron::Raw(r) = &p.neuron else { continue };
        check_raw_encoding(&p.label, r)?;
        let obj = || format!("population '{}'", p.label);
        let out = |field: &str, value: String, range: String| {
            Err(lower_err(obj(), format!("{field} = {value} is out of range: allowed {range}")))
        };
        if r.vth_mant > limits.vth_mant_max {
            return out("vth_mant", r.vth_mant.to_string(), format!("0..={}", limits.vth_mant_max));
        }
        if r.bias_mant.unsigned_abs() > limits.bias_mant_max {
            let m = limits.bias_mant_max;
            return out("bias_mant", r.bias_mant.to_string(), format!("-{m}..={m}"));
        }
        if u32::from(r.bias_exp) > limits.bias_exp_max {
            return out("bias_exp", r.bias_exp.to_string(), format!("0..={}", limits.bias_exp_max));
        }
        let delay = u32::from(r.refract_delay);
        if delay < limits.refract_delay_min || delay > limits.refract_delay_max {
            let range = format!("{}..={} steps", limits.refract_delay_min, limits.refract_delay_max);
            return out("refract_delay", delay.to_string(), range);
        }
    }
    Ok(())
}

/// Lowers a network to blocks. Checks every reference and size, naming the object.
pub fn lower(net: &Network) -> Result<Model, LowerError> {
    if !(net.dt > 0.0 && net.dt.is_finite()) {
        return Err(lower_err(
            format!("network '{}'", net.name),
            format!("dt = {} must be a positive number of seconds", net.dt),
        ));
    }
    let dt = net.dt;
    let mut names: HashMap<&str, Source> = HashMap::new();
    for (i, p) in net.populations.iter().enumerate() {
        if names.insert(&p.label, Source::Population(i)).is_some() {
            return Err(lower_err(format!("population '{}'", p.label), "the label is used twice"));
        }
        if p.n_neurons == 0 {
            return Err(lower_err(format!("population '{}'", p.label), "n_neurons must be at least 1"));
        }
    }
    for (i, inp) in net.inputs.iter().enumerate() {
        if names.insert(&inp.label, Source::Input(i)).is_some() {
            return Err(lower_err(
                format!("input '{}'", inp.label),
                "the label is used twice (labels are shared by populations and inputs)",
            ));
        }
    }
    let mut warnings = Vec::new();

    // Step currents and constant currents.
    let mut constant_current = vec![0.0_f64; net.populations.len()];
    let mut step_currents = Vec::new();
    for inp in &net.inputs {
        if let InputKind::Current { target, amplitude, start, stop } = &inp.kind {
            let Some(Source::Population(p)) = names.get(target.as_str()) else {
                return Err(lower_err(
                    format!("input '{}'", inp.label),
                    format!("target '{target}' is not a population"),
                ));
            };
            if *start <= 1 && stop.is_none() {
                constant_current[*p] += amplitude;
            } else {
                step_currents.push(StepCurrent {
                    label: inp.label.clone(),
                    population: *p,
                    amplitude: *amplitude,
                    start: *start,
                    stop: *stop,
                });
            }
        }
    }

    // The filter of each population: the largest tau_s of its inputs (nengo-loihi's rule).
    let mut tau_s: Vec<Option<f64>> = vec![None; net.populations.len()];
    for c in &net.connections {
        let Some(Source::Population(post)) = names.get(c.post.as_str()) else { continue };
        if let Some(t) = c.tau_s {
            if !(t >= 0.0 && t.is_finite()) {
                return Err(lower_err(
                    format!("connection '{}'", c.label()),
                    format!("tau_s = {t} must be >= 0 seconds"),
                ));
            }
            match tau_s[*post] {
                None => tau_s[*post] = Some(t),
                Some(old) if t > old => {
                    warnings.push(format!(
                        "population '{}': tau_s is currently {old}, which is smaller than {t} (connection '{}'); using {t}",
                        c.post,
                        c.label()
                    ));
                    tau_s[*post] = Some(t);
                }
                Some(old) if t < old => warnings.push(format!(
                    "population '{}': tau_s is already set to {old}, which is larger than {t} (connection '{}'); using {old}",
                    c.post,
                    c.label()
                )),
                Some(_) => {}
            }
        }
    }

    let mut blocks = Vec::with_capacity(net.populations.len());
    let mut origins = Vec::with_capacity(net.populations.len());
    for (i, p) in net.populations.iter().enumerate() {
        let obj = || format!("population '{}'", p.label);
        let n = p.n_neurons;
        let float_params = |vth: f64, bias: &PerNeuron, gain: &PerNeuron| -> Result<Vec<f64>, LowerError> {
            if !bias.len_ok(n) || !gain.len_ok(n) {
                return Err(lower_err(obj(), format!("bias and gain need 1 or {n} values")));
            }
            if !(vth > 0.0) {
                return Err(lower_err(obj(), format!("vth = {vth} must be positive")));
            }
            Ok((0..n).map(|k| bias.get(k) + constant_current[i]).collect())
        };
        let configured = match &p.neuron {
            Neuron::Lif(l) => {
                if !(l.tau_rc > 0.0) || !(l.tau_ref >= 0.0) {
                    return Err(lower_err(obj(), "tau_rc must be > 0 and tau_ref >= 0 seconds"));
                }
                let bias = float_params(l.vth, &l.bias, &l.gain)?;
                let kind =
                    NeuronKind::Lif { tau_rc: l.tau_rc, tau_ref: l.tau_ref, min_voltage: l.min_voltage };
                Some(configure_compartments(kind, n, l.vth, &bias, tau_s[i], dt))
            }
            Neuron::Relu(r) => {
                let bias = float_params(r.vth, &r.bias, &r.gain)?;
                Some(configure_compartments(
                    NeuronKind::Relu { tau_ref: r.tau_ref },
                    n,
                    r.vth,
                    &bias,
                    tau_s[i],
                    dt,
                ))
            }
            Neuron::NonSpiking(r) => {
                let bias = float_params(r.vth, &r.bias, &r.gain)?;
                Some(configure_compartments(NeuronKind::NonSpiking, n, r.vth, &bias, tau_s[i], dt))
            }
            Neuron::Raw(_) => None,
        };
        let block = match (configured, &p.neuron) {
            (Some(c), _) => ModelBlock::Float(FloatBlock {
                label: p.label.clone(),
                compartments: c.map_err(|e| lower_err(obj(), e.0))?,
                synapses: Vec::new(),
                axons: Vec::new(),
                tau_s: tau_s[i],
            }),
            (None, Neuron::Raw(r)) => {
                check_raw_encoding(&p.label, r)?;
                if constant_current[i] != 0.0 {
                    return Err(lower_err(
                        obj(),
                        "currents into raw populations are not supported; set bias_mant",
                    ));
                }
                ModelBlock::Fixed(Block {
                    label: p.label.clone(),
                    compartments: Compartments {
                        decay_u: vec![i32::from(r.decay_u); n],
                        decay_v: vec![i32::from(r.decay_v); n],
                        vth_mant: vec![r.vth_mant as i32; n],
                        bias_mant: vec![r.bias_mant; n],
                        bias_exp: vec![i32::from(r.bias_exp); n],
                        refract_delay: vec![i32::from(r.refract_delay); n],
                        enable_noise: vec![false; n],
                        vmin: (-(1_i64 << r.vmin_exp) + 1) as i32,
                        vmax: ((1_i64 << (VMAX_EXP_BASE + 2 * u32::from(r.vmax_exp))) - 1) as i32,
                        noise_exp: 1,
                        noise_mant_offset: 0,
                        noise_at_membrane: 0,
                    },
                    synapses: Vec::new(),
                    axons: Vec::new(),
                })
            }
            (None, _) => unreachable!("only raw populations skip configuration"),
        };
        blocks.push(block);
        origins.push(BlockOrigin { population: i, start: 0, stop: n });
    }

    let mut inputs: Vec<ModelInput> = Vec::new();
    let mut input_index = vec![usize::MAX; net.inputs.len()];
    for (i, inp) in net.inputs.iter().enumerate() {
        let schedule = match &inp.kind {
            InputKind::Spikes(list) => {
                for (t, srcs) in list {
                    if let Some(bad) = srcs.iter().find(|&&s| s >= inp.n_outputs) {
                        return Err(lower_err(
                            format!("input '{}'", inp.label),
                            format!(
                                "step {t} lists source {bad}, but the input has {} sources",
                                inp.n_outputs
                            ),
                        ));
                    }
                }
                InputSchedule::Spikes(list.clone())
            }
            InputKind::Regular { period, phase } => InputSchedule::Regular { period: *period, phase: *phase },
            InputKind::Host => InputSchedule::Host,
            InputKind::Current { .. } => continue,
        };
        input_index[i] = inputs.len();
        inputs.push(ModelInput {
            label: inp.label.clone(),
            n_sources: inp.n_outputs,
            axons: Vec::new(),
            schedule,
        });
    }

    for c in &net.connections {
        add_connection(net, c, &names, &input_index, &mut blocks, &mut inputs, dt)?;
    }
    Ok(Model { dt, blocks, origins, inputs, step_currents, warnings })
}

fn add_connection(
    net: &Network,
    c: &Connection,
    names: &HashMap<&str, Source>,
    input_index: &[usize],
    blocks: &mut [ModelBlock],
    inputs: &mut [ModelInput],
    dt: f64,
) -> Result<(), LowerError> {
    let label = c.label();
    let obj = || format!("connection '{label}'");
    let (n_pre, pre_is_input, pre_idx) = match names.get(c.pre.as_str()) {
        Some(Source::Population(p)) => (net.populations[*p].n_neurons, false, *p),
        Some(Source::Input(i)) => {
            if input_index[*i] == usize::MAX {
                return Err(lower_err(
                    obj(),
                    format!("pre '{}' is a current input, which has no spikes to connect", c.pre),
                ));
            }
            (net.inputs[*i].n_outputs, true, input_index[*i])
        }
        None => return Err(lower_err(obj(), format!("pre '{}' is not a population or input", c.pre))),
    };
    let Some(Source::Population(post)) = names.get(c.post.as_str()) else {
        return Err(lower_err(obj(), format!("post '{}' is not a population", c.post)));
    };
    let post = *post;
    let n_post = net.populations[post].n_neurons;
    let gain: Option<&PerNeuron> = match &net.populations[post].neuron {
        Neuron::Lif(l) => Some(&l.gain),
        Neuron::Relu(r) | Neuron::NonSpiking(r) => Some(&r.gain),
        Neuron::Raw(_) => None,
    };
    // Rows of (weights, indices), one per pre neuron.
    let mut rows: Vec<(Vec<f64>, Vec<u32>)> = vec![(Vec::new(), Vec::new()); n_pre];
    match &c.weights {
        Weights::Dense(m) => {
            if m.len() != n_pre || m.iter().any(|r| r.len() != n_post) {
                return Err(lower_err(
                    obj(),
                    format!("dense weights must be {n_pre} rows (pre) of {n_post} values (post)"),
                ));
            }
            for (i, r) in m.iter().enumerate() {
                rows[i] = (r.clone(), (0..n_post as u32).collect());
            }
        }
        Weights::All(w) => {
            for row in rows.iter_mut() {
                *row = (vec![*w; n_post], (0..n_post as u32).collect());
            }
        }
        Weights::OneToOne(w) => {
            if n_pre != n_post {
                return Err(lower_err(
                    obj(),
                    format!("one-to-one weights need equal sizes, got {n_pre} -> {n_post}"),
                ));
            }
            for (i, row) in rows.iter_mut().enumerate() {
                *row = (vec![*w], vec![i as u32]);
            }
        }
        Weights::Sparse(list) => {
            let mut sorted = list.clone();
            sorted.sort_by_key(|&(i, j, _)| (i, j));
            for w in sorted.windows(2) {
                if w[0].0 == w[1].0 && w[0].1 == w[1].1 {
                    return Err(lower_err(
                        obj(),
                        format!("sparse weight ({}, {}) is given twice", w[0].0, w[0].1),
                    ));
                }
            }
            for (i, j, w) in sorted {
                if i >= n_pre || j >= n_post {
                    return Err(lower_err(
                        obj(),
                        format!("sparse weight ({i}, {j}) is outside {n_pre} x {n_post}"),
                    ));
                }
                rows[i].0.push(w);
                rows[i].1.push(j as u32);
            }
        }
    }
    if let Some(bad) = rows.iter().flat_map(|r| r.0.iter()).find(|w| !w.is_finite()) {
        return Err(lower_err(obj(), format!("weight {bad} is not a finite number")));
    }
    let target_block = &mut blocks[post];
    let synapse_index;
    match target_block {
        ModelBlock::Float(fb) => {
            if c.weight_exp.is_some() {
                return Err(lower_err(obj(), "weight_exp is only for connections into raw populations"));
            }
            let gain = gain.expect("float populations have a gain");
            let entries: Vec<WeightEntry<f32>> = rows
                .into_iter()
                .map(|(w, idx)| {
                    let w32 = w.iter().zip(&idx).map(|(&x, &j)| (x * gain.get(j as usize)) as f32).collect();
                    WeightEntry::row(w32, idx)
                })
                .collect();
            let learning = match &c.learning_rule {
                None => None,
                Some(rule) => match parse_pes(rule) {
                    Some(Ok((lr, pre_tau))) => {
                        let float_tau = pre_tau / dt;
                        let tracing_tau = float_tau.round();
                        if tracing_tau < 1.0 {
                            return Err(lower_err(
                                obj(),
                                format!("PES pre_tau {pre_tau} s is shorter than one step"),
                            ));
                        }
                        if !n_post.is_multiple_of(2) {
                            return Err(lower_err(obj(), format!("PES needs a post population of 2 x n_errors neurons (on/off pairs), got {n_post}")));
                        }
                        let learning_rate =
                            lr * dt / n_pre as f64 / PES_ERROR_SCALE * f64::from(PES_LEARN_EPOCH);
                        let tracing_mag = -(-1.0 / tracing_tau).exp_m1() / (dt * dt);
                        Some(FloatLearning::Pes {
                            learning_rate,
                            tracing_tau,
                            tracing_mag,
                            wgt_exp: PES_WGT_EXP,
                        })
                    }
                    Some(Err(m)) => return Err(lower_err(obj(), m)),
                    None => Some(FloatLearning::Rule {
                        rule: rule.clone(),
                        reinforcement: c.reinforcement.clone(),
                    }),
                },
            };
            let mut g = SynapseGroup {
                label: label.clone(),
                n_axons: n_pre,
                entries,
                axon_to_weight_map: None,
                axon_compartment_bases: None,
                pop_type: PopType::Discrete,
                format: SynapseFormat {
                    weight_exp: 0,
                    weight_bits: DEFAULT_WEIGHT_BITS,
                    fanout_type: 1,
                    compression: COMPRESSION_DENSE,
                    idx_bits: 0,
                    n_synapses: DEFAULT_N_SYNAPSES,
                    delay_bits: 0,
                    tag_bits: 0,
                },
                learning,
                delay: c.delay,
            };
            g.format = matrix_format(&g, c.delay)
                .ok_or_else(|| lower_err(obj(), "target indices need more than 12 bits"))?;
            fb.synapses.push(g);
            synapse_index = fb.synapses.len() - 1;
        }
        ModelBlock::Fixed(b) => {
            let exp = i32::from(c.weight_exp.unwrap_or(0));
            if !(-6..=7).contains(&exp) {
                return Err(lower_err(obj(), format!("weight_exp {exp} is outside -6..=7")));
            }
            let mut entries = Vec::with_capacity(rows.len());
            for (w, idx) in rows {
                let mut ints = Vec::with_capacity(w.len());
                for x in w {
                    if x.fract() != 0.0 || !(-256.0..=255.0).contains(&x) {
                        return Err(lower_err(
                            obj(),
                            format!("weights into a raw population are mantissas in -256..=255, got {x}"),
                        ));
                    }
                    ints.push((x as i32) << (6 + exp));
                }
                entries.push(WeightEntry::row(ints, idx));
            }
            let learning = c.learning_rule.as_ref().map(|rule| crate::block::Learning::Rule {
                rule: rule.clone(),
                reinforcement: c.reinforcement.clone(),
            });
            let mut g = SynapseGroup {
                label: label.clone(),
                n_axons: n_pre,
                entries,
                axon_to_weight_map: None,
                axon_compartment_bases: None,
                pop_type: PopType::Discrete,
                format: SynapseFormat {
                    weight_exp: exp,
                    weight_bits: DEFAULT_WEIGHT_BITS,
                    fanout_type: 1,
                    compression: COMPRESSION_DENSE,
                    idx_bits: 0,
                    n_synapses: DEFAULT_N_SYNAPSES,
                    delay_bits: 0,
                    tag_bits: 0,
                },
                learning,
                delay: c.delay,
            };
            let mut f = matrix_format(&g, c.delay)
                .ok_or_else(|| lower_err(obj(), "target indices need more than 12 bits"))?;
            f.weight_exp = exp;
            g.format = f;
            b.synapses.push(g);
            synapse_index = b.synapses.len() - 1;
        }
    }
    let axon = Axon {
        label,
        target: SynapseTarget { block: BlockIdx(post), synapse: synapse_index },
        n_axons: n_pre,
        compartment_map: None,
        compartment_atoms: None,
        slots_per_axon: 1,
    };
    if pre_is_input {
        inputs[pre_idx].axons.push(axon);
    } else {
        blocks[pre_idx].axons_mut().push(axon);
    }
    Ok(())
}
