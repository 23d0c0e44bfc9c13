//! `compile`: network -> blocks -> split -> discretize -> allocate -> chip image, with the
//! per-core accounting, probes and host-input maps a runner needs.

use std::collections::HashMap;

use chip::{
    AxonIdx, AxonTarget, BoardImage, BoardSpec, CompartmentIdx, CompartmentParams, CoreAddress, CoreImage,
    CoreNoise, HostSource, InputAxon, Resource, SynapseEntry, SynapseEntryIdx, SynapseGroupIdx, SynapseRow,
};
use serde::{Deserialize, Serialize};

use crate::allocate::{
    allocate, chip_format, engine_rule, learning_key, AllocError, AllocState, Allocator, BlockNeeds,
};
use crate::block::{Block, Learning};
use crate::discretize::{discretize_block, DiscretizeInfo};
use crate::lower::{lower, BlockOrigin, InputSchedule, Model, ModelBlock, StepCurrent};
use crate::network::{Network, ProbeKind};
use crate::split::split_model;
use crate::utilization::{BlockLimits, BlockUtilization};

/// Compile options (plain struct with defaults).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Options {
    pub allocator: Allocator,
    /// Split blocks larger than a core (nengo-loihi always does).
    pub split: bool,
    /// Firing rate assumed by the energy estimate of `compile` when no run is available (Hz).
    pub assumed_rate_hz: f64,
}

impl Default for Options {
    fn default() -> Self {
        Options { allocator: Allocator::CorePerBlock, split: true, assumed_rate_hz: 10.0 }
    }
}

/// Why a network does not compile. `ResourceExhausted` is the board running out; the other
/// variants are problems with the network; `Internal` always represents a bug in the compiler.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CompileError {
    #[error("{object}: {message}")]
    Invalid { object: String, message: String },
    #[error("{object}: {resource} ({needed}) exceeded max ({available}); board utilization at that moment: {utilization}")]
    ResourceExhausted { object: String, resource: Resource, needed: u64, available: u64, utilization: String },
    #[error("internal compiler error (a bug): {0}")]
    Internal(String),
}

impl CompileError {
    pub fn is_resource_exhausted(&self) -> bool {
        matches!(self, CompileError::ResourceExhausted { .. })
    }
}

/// Where a block sits: its core and the offset of its first compartment there.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Placement {
    pub core: CoreAddress,
    pub compartment_offset: u32,
}

/// A probe resolved to compartments.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResolvedProbe {
    pub label: String,
    pub kind: ProbeKind,
    pub population: String,
    /// (population neuron index, core, compartment on that core).
    pub compartments: Vec<(usize, CoreAddress, CompartmentIdx)>,
}

/// A step current resolved to chip current units per compartment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResolvedCurrent {
    pub label: String,
    pub start: u64,
    pub stop: Option<u64>,
    pub injections: Vec<(CoreAddress, CompartmentIdx, i32)>,
}

/// An input of the compiled network: its host sources (one per input neuron) and schedule.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CompiledInput {
    pub label: String,
    pub schedule: InputSchedule,
    /// Host source index of each input neuron.
    pub sources: Vec<u32>,
}

/// A learning synapse group on a core. For a learning-engine rule, `learning_profile` is the
/// index into the core's `CoreImage::learning_profiles` that the (plastic) group names; for PES it
/// numbers the host-side PES learners of the core (the group itself stays static on the chip).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LearningSite {
    pub core: CoreAddress,
    pub synapse_group: u32,
    pub learning_profile: u8,
    pub synapse_label: String,
    pub learning: Learning,
}

/// A compiled network.
#[derive(Debug, Clone, Serialize)]
pub struct Compiled {
    pub network: String,
    pub dt: f64,
    pub seed: u64,
    #[serde(skip)]
    pub spec: BoardSpec,
    pub allocator: Allocator,
    pub population_labels: Vec<String>,
    pub blocks: Vec<Block>,
    pub infos: Vec<Option<DiscretizeInfo>>,
    pub origins: Vec<BlockOrigin>,
    pub placements: Vec<Placement>,
    #[serde(skip)]
    pub image: BoardImage,
    #[serde(skip)]
    pub alloc: AllocState,
    pub inputs: Vec<CompiledInput>,
    pub probes: Vec<ResolvedProbe>,
    pub currents: Vec<ResolvedCurrent>,
    pub learning: Vec<LearningSite>,
    pub warnings: Vec<String>,
    /// For each core of `image.cores` (same order), the first input axon of each (block, synapse).
    #[serde(skip)]
    pub axon_bases: HashMap<(usize, usize), u32>,
    /// For each (block, synapse), the first synapse entry on its core.
    #[serde(skip)]
    pub entry_bases: HashMap<(usize, usize), u32>,
}

fn invalid(object: impl Into<String>, message: impl Into<String>) -> CompileError {
    CompileError::Invalid { object: object.into(), message: message.into() }
}

/// A short utilization text of an allocation state (cores used, compartments).
pub fn utilization_text(state: &AllocState, spec: &BoardSpec) -> String {
    let compartments: u64 = state.cores.iter().map(|c| c.compartments).sum();
    let mut chips: Vec<u32> = state.cores.iter().map(|c| c.address.chip.0).collect();
    chips.sort_unstable();
    chips.dedup();
    format!(
        "{} of {} cores on {} of {} chips, {} compartments",
        state.cores.len(),
        spec.total_cores(),
        chips.len(),
        spec.n_chips,
        compartments
    )
}

pub(crate) fn alloc_error(e: AllocError, state: &AllocState, spec: &BoardSpec) -> CompileError {
    CompileError::ResourceExhausted {
        object: e.object,
        resource: e.resource,
        needed: e.needed,
        available: e.available,
        utilization: utilization_text(state, spec),
    }
}

/// Block limits of a chip spec, for splitting and the utilization lines.
pub fn block_limits(spec: &BoardSpec) -> BlockLimits {
    let l = &spec.chip.core;
    BlockLimits {
        max_compartments: u64::from(l.max_compartments),
        max_in_axons: u64::from(l.max_input_axons),
        max_out_axons: u64::from(l.max_output_axons),
        max_synapse_bits: l.max_synapse_bits,
        memory: crate::block::SynapseMemoryLayout {
            chunk_header_bits: u64::from(l.synapse_chunk_header_bits),
            word_bits: u64::from(l.synapse_word_bits),
        },
    }
}

/// Blocks, their discretizer intermediates (`None` for raw blocks) and the warnings.
pub type DiscretizedModel = (Vec<Block>, Vec<Option<DiscretizeInfo>>, Vec<String>);

/// Discretizes every block of a lowered (and split) model.
pub fn discretize_model(model: &Model) -> Result<DiscretizedModel, CompileError> {
    let mut blocks = Vec::with_capacity(model.blocks.len());
    let mut infos = Vec::with_capacity(model.blocks.len());
    let mut warnings = Vec::new();
    let mut learning_index = 0;
    for b in &model.blocks {
        match b {
            ModelBlock::Float(fb) => {
                let d = discretize_block(fb, learning_index)
                    .map_err(|e| invalid(format!("population block '{}'", e.label), e.reason))?;
                learning_index +=
                    d.block.synapses.iter().filter(|s| matches!(s.learning, Some(Learning::Pes(_)))).count();
                for w in d.warnings {
                    let w = format!("block '{}': {w}", fb.label);
                    if !warnings.contains(&w) {
                        warnings.push(w);
                    }
                }
                blocks.push(d.block);
                infos.push(Some(d.info));
            }
            ModelBlock::Fixed(fb) => {
                blocks.push(fb.clone());
                infos.push(None);
            }
        }
    }
    Ok((blocks, infos, warnings))
}

/// Rejects populations and inputs larger than the whole board before anything is allocated, so that a
/// file asking for 10^12 neurons is a resource error rather than an out-of-memory abort.
pub(crate) fn check_sizes(net: &Network, spec: &BoardSpec) -> Result<(), CompileError> {
    let cores = spec.total_cores();
    let compartments = cores.saturating_mul(spec.chip.core.max_compartments as u64);
    let input_axons = cores.saturating_mul(spec.chip.core.max_input_axons as u64);
    let too_big =
        |object: String, resource: Resource, needed: u64, available: u64| CompileError::ResourceExhausted {
            object,
            resource,
            needed,
            available,
            utilization: format!("nothing placed yet ({cores} cores on the board)"),
        };
    for p in &net.populations {
        if p.n_neurons as u64 > compartments {
            let object = format!("population '{}'", p.label);
            return Err(too_big(object, Resource::Compartments, p.n_neurons as u64, compartments));
        }
    }
    crate::lower::check_network_limits(net, &spec.chip.core).map_err(|e| invalid(e.object, e.message))?;
    for i in &net.inputs {
        if i.n_outputs as u64 > input_axons {
            let object = format!("input '{}'", i.label);
            return Err(too_big(object, Resource::InputAxons, i.n_outputs as u64, input_axons));
        }
    }
    Ok(())
}

/// Compiles a network onto a board. Pure: no I/O, deterministic.
pub fn compile(net: &Network, spec: &BoardSpec, options: &Options) -> Result<Compiled, CompileError> {
    check_sizes(net, spec)?;
    let model = lower(net).map_err(|e| invalid(e.object, e.message))?;
    let limits = block_limits(spec);
    let model = if options.split {
        split_model(model, &limits).map_err(|m| invalid(format!("network '{}'", net.name), m))?
    } else {
        model
    };
    let (blocks, infos, mut warnings) = discretize_model(&model)?;
    let mut all_warnings = model.warnings.clone();
    all_warnings.append(&mut warnings);
    for b in &blocks {
        if b.compartments.len() as u64 > limits.max_compartments {
            return Err(CompileError::ResourceExhausted {
                object: format!("block '{}'", b.label),
                resource: Resource::Compartments,
                needed: b.compartments.len() as u64,
                available: limits.max_compartments,
                utilization: "nothing allocated yet (splitting is off)".into(),
            });
        }
    }
    let needs: Vec<BlockNeeds> = blocks.iter().map(|b| BlockNeeds::of(b, spec)).collect();
    let state = match allocate(&blocks, &needs, spec, options.allocator) {
        Ok(s) => s,
        Err(failed) => {
            let (e, partial) = *failed;
            return Err(alloc_error(e, &partial, spec));
        }
    };
    let mut compiled = Compiled {
        network: net.name.clone(),
        dt: model.dt,
        seed: net.seed,
        spec: spec.clone(),
        allocator: options.allocator,
        population_labels: net.populations.iter().map(|p| p.label.clone()).collect(),
        blocks,
        infos,
        origins: model.origins.clone(),
        placements: Vec::new(),
        image: BoardImage::default(),
        alloc: state,
        inputs: Vec::new(),
        probes: Vec::new(),
        currents: Vec::new(),
        learning: Vec::new(),
        warnings: all_warnings,
        axon_bases: HashMap::new(),
        entry_bases: HashMap::new(),
    };
    build_image(&mut compiled, &model)?;
    resolve_probes(&mut compiled, net)?;
    resolve_currents(&mut compiled, &model.step_currents)?;
    Ok(compiled)
}

fn enc<T: TryFrom<i64>>(value: i64, object: &str, field: &str, range: &str) -> Result<T, CompileError> {
    T::try_from(value)
        .map_err(|_| invalid(object, format!("{field} = {value} cannot be encoded (allowed {range})")))
}

/// Encoded compartment parameters of compartment `i` of a block.
pub(crate) fn compartment_params(b: &Block, i: usize) -> Result<CompartmentParams, CompileError> {
    let c = &b.compartments;
    let obj = format!("block '{}' compartment {i}", b.label);
    Ok(CompartmentParams {
        decay_u: enc(i64::from(c.decay_u[i]), &obj, "decay_u", "0..=4095")?,
        decay_v: enc(i64::from(c.decay_v[i]), &obj, "decay_v", "0..=4095")?,
        vth_mant: enc(i64::from(c.vth_mant[i]), &obj, "vth_mant", "0..=131071")?,
        bias_mant: c.bias_mant[i],
        bias_exp: enc(i64::from(c.bias_exp[i]), &obj, "bias_exp", "0..=7")?,
        refract_delay: enc(i64::from(c.refract_delay[i]), &obj, "refract_delay", "0..=255 steps")?,
        noise_enabled: c.enable_noise[i],
    })
}

/// The rows of one weight entry in chip form.
pub(crate) fn entry_rows(
    s: &crate::block::Synapse,
    e: usize,
    object: &str,
) -> Result<Vec<SynapseRow>, CompileError> {
    let entry = &s.entries[e];
    let real_exp = s.format.real_weight_exp();
    let mut rows = Vec::with_capacity(entry.n_atoms);
    for atom in 0..entry.n_atoms {
        let ws = entry.atom_weights(atom);
        let idx = entry.atom_indices(atom);
        let mut mant = Vec::with_capacity(ws.len());
        for &w in ws {
            let m = if real_exp >= 0 { w >> real_exp } else { w << -real_exp };
            if m << real_exp.max(0) != w || !(-256..=255).contains(&m) {
                return Err(CompileError::Internal(format!(
                    "{object}: weight {w} is not a 9-bit mantissa shifted by {real_exp}"
                )));
            }
            mant.push(m as i16);
        }
        let targets = idx
            .iter()
            .map(|&t| {
                u16::try_from(t)
                    .map_err(|_| invalid(object, format!("target index {t} does not fit 16 bits")))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let delays = if s.delay > 0 { vec![s.delay; ws.len()] } else { Vec::new() };
        rows.push(SynapseRow { targets, weight_mant: mant, delays });
    }
    Ok(rows)
}

/// Builds the chip image from the blocks and the allocation.
fn build_image(c: &mut Compiled, model: &Model) -> Result<(), CompileError> {
    let n_blocks = c.blocks.len();
    let mut placements = vec![Placement { core: CoreAddress::default(), compartment_offset: 0 }; n_blocks];
    let mut cores: Vec<CoreImage> = Vec::with_capacity(c.alloc.cores.len());
    // (core index, reinforcement population label, channel) to wire once every block is placed.
    let mut reward_wiring: Vec<(usize, String, u32)> = Vec::new();
    // Pass 1: compartments, synapse tables and input axons per core.
    for acct in &c.alloc.cores {
        let mut img = CoreImage::new(acct.address);
        img.vmin = acct.vmin;
        img.vmax = acct.vmax;
        if let Some((exp, offset, at_membrane)) = acct.noise {
            img.noise = CoreNoise { exp: exp as i8, mant_offset: offset, at_membrane: at_membrane == 1 };
        }
        let mut formats: HashMap<chip::SynapseGroup, u32> = HashMap::new();
        let mut profiles: HashMap<String, u8> = HashMap::new();
        let mut pes_numbers: HashMap<String, u8> = HashMap::new();
        let mut reward_labels: HashMap<String, u32> = HashMap::new();
        for &bi in &acct.blocks {
            let b = &c.blocks[bi];
            let offset = img.compartments.len() as u32;
            placements[bi] = Placement { core: acct.address, compartment_offset: offset };
            for i in 0..b.compartments.len() {
                img.push_compartment(compartment_params(b, i)?);
            }
            for (si, s) in b.synapses.iter().enumerate() {
                let object = format!("block '{}' synapse '{}'", b.label, s.label);
                let profile = match &s.learning {
                    Some(l) => {
                        let key = learning_key(l);
                        // Engine profiles and host PES learners are numbered apart on each core.
                        let numbers = if engine_rule(s).is_some() { &mut profiles } else { &mut pes_numbers };
                        let next = numbers.len() as u8;
                        let p = *numbers.entry(key).or_insert(next);
                        if p == next {
                            if let Some((rule, reinforcement)) = engine_rule(s) {
                                let program =
                                    crate::learn::compile_rule(&s.label, rule, &c.spec.chip.learning)?;
                                let channel = match reinforcement {
                                    Some(label) => {
                                        let next_channel = reward_labels.len() as u32;
                                        let ch =
                                            *reward_labels.entry(label.to_owned()).or_insert(next_channel);
                                        reward_wiring.push((cores.len(), label.to_owned(), ch));
                                        ch
                                    }
                                    None => {
                                        if crate::learn::reads_reward(&program) {
                                            return Err(invalid(
                                                format!("connection '{}'", s.label),
                                                format!("learning rule `{rule}` reads r0/r1 but the connection names no reinforcement channel"),
                                            ));
                                        }
                                        0
                                    }
                                };
                                img.learning_profiles.push(crate::learn::rule_profile(program, channel));
                            }
                        }
                        Some(p)
                    }
                    None => None,
                };
                let f = chip_format(s, engine_rule(s).and(profile));
                let next = img.synapse_groups.len() as u32;
                let g = *formats.entry(f).or_insert_with(|| {
                    img.synapse_groups.push(f);
                    next
                });
                if let (Some(l), Some(p)) = (&s.learning, profile) {
                    c.learning.push(LearningSite {
                        core: acct.address,
                        synapse_group: g,
                        learning_profile: p,
                        synapse_label: s.label.clone(),
                        learning: l.clone(),
                    });
                }
                let entry_base = img.synapse_entries.len() as u32;
                for e in 0..s.entries.len() {
                    img.synapse_entries
                        .push(SynapseEntry { group: SynapseGroupIdx(g), rows: entry_rows(s, e, &object)? });
                }
                c.entry_bases.insert((bi, si), entry_base);
                c.axon_bases.insert((bi, si), img.input_axons.len() as u32);
                for a in 0..s.n_axons {
                    let base = s.axon_compartment_bases.as_ref().map_or(0, |v| v[a]);
                    img.input_axons.push(InputAxon {
                        entry: SynapseEntryIdx(entry_base + s.weight_entry_of_axon(a) as u32),
                        compartment_base: if base < 0 { -1 } else { offset as i32 + base },
                    });
                }
            }
        }
        img.reward_channels = reward_labels.len() as u32;
        cores.push(img);
    }
    // Reinforcement channels: every compartment of the named population sends its spikes as r0
    // spikes to the channel.
    for (ci, label, channel) in reward_wiring {
        let pop = c.population_labels.iter().position(|p| *p == label).ok_or_else(|| {
            invalid(
                format!("reinforcement channel '{label}'"),
                "names no population (a reward must be the spikes of a population on the chip)",
            )
        })?;
        let target = cores[ci].address;
        for (bi, o) in c.origins.iter().enumerate() {
            if o.population != pop {
                continue;
            }
            let src = placements[bi];
            let src_core = c.alloc.cores.iter().position(|a| a.address == src.core).ok_or_else(|| {
                CompileError::Internal(format!("block {bi} is placed on {} which has no account", src.core))
            })?;
            for i in 0..c.blocks[bi].compartments.len() {
                cores[src_core].reward_outputs.push(chip::RewardOutput {
                    compartment: chip::CompartmentIdx(src.compartment_offset + i as u32),
                    core: target,
                    channel: chip::learning::RewardChannelIdx(channel),
                });
            }
        }
    }
    // Pass 2: output axons.
    for (ci, acct) in c.alloc.cores.iter().enumerate() {
        for &bi in &acct.blocks {
            let b = &c.blocks[bi];
            let offset = placements[bi].compartment_offset as usize;
            for a in &b.axons {
                let t = a.target.block.0;
                let base = c.axon_bases[&(t, a.target.synapse)];
                for i in 0..b.compartments.len() {
                    if let Some(ax) = a.axon_of(i) {
                        cores[ci].output_axons[offset + i].push(AxonTarget {
                            core: placements[t].core,
                            axon: AxonIdx(base + ax as u32),
                            atom: a.atom_of(i) as u16,
                        });
                    }
                }
            }
        }
    }
    // Host sources, one per input neuron.
    let mut host_sources = Vec::new();
    for inp in &model.inputs {
        let mut sources = Vec::with_capacity(inp.n_sources);
        for i in 0..inp.n_sources {
            let mut dest = Vec::new();
            for a in &inp.axons {
                if let Some(ax) = a.axon_of(i) {
                    let t = a.target.block.0;
                    dest.push(AxonTarget {
                        core: placements[t].core,
                        axon: AxonIdx(c.axon_bases[&(t, a.target.synapse)] + ax as u32),
                        atom: a.atom_of(i) as u16,
                    });
                }
            }
            sources.push(host_sources.len() as u32);
            host_sources.push(HostSource { destinations: dest });
        }
        c.inputs.push(CompiledInput { label: inp.label.clone(), schedule: inp.schedule.clone(), sources });
    }
    c.placements = placements;
    c.image = BoardImage { cores, host_sources };
    Ok(())
}

/// The (core, compartment) of neuron `k` of population `p`.
pub fn locate_neuron(c: &Compiled, p: usize, k: usize) -> Option<(CoreAddress, CompartmentIdx)> {
    c.origins.iter().enumerate().find_map(|(bi, o)| {
        (o.population == p && k >= o.start && k < o.stop).then(|| {
            let pl = c.placements[bi];
            (pl.core, CompartmentIdx(pl.compartment_offset + (k - o.start) as u32))
        })
    })
}

fn resolve_probes(c: &mut Compiled, net: &Network) -> Result<(), CompileError> {
    for probe in &net.probes {
        let obj = format!("probe '{}'", probe.label);
        let Some(p) = net.populations.iter().position(|x| x.label == probe.target) else {
            return Err(invalid(obj, format!("target '{}' is not a population", probe.target)));
        };
        let n = net.populations[p].n_neurons;
        let neurons: Vec<usize> = probe.neurons.clone().unwrap_or_else(|| (0..n).collect());
        let mut compartments = Vec::with_capacity(neurons.len());
        for k in neurons {
            let Some((core, cx)) = locate_neuron(c, p, k) else {
                return Err(invalid(
                    obj,
                    format!("neuron {k} is outside population '{}' of {n}", probe.target),
                ));
            };
            compartments.push((k, core, cx));
        }
        c.probes.push(ResolvedProbe {
            label: probe.label.clone(),
            kind: probe.kind,
            population: probe.target.clone(),
            compartments,
        });
    }
    Ok(())
}

fn resolve_currents(c: &mut Compiled, currents: &[StepCurrent]) -> Result<(), CompileError> {
    for sc in currents {
        let mut injections = Vec::new();
        for (bi, o) in c.origins.iter().enumerate() {
            if o.population != sc.population {
                continue;
            }
            let Some(info) = &c.infos[bi] else {
                return Err(invalid(
                    format!("input '{}'", sc.label),
                    "currents into raw populations are not supported",
                ));
            };
            for k in 0..(o.stop - o.start) {
                let scale = if info.b_scale.len() == 1 { info.b_scale[0] } else { info.b_scale[k] };
                let value = crate::numeric::round_f64(sc.amplitude * scale);
                let pl = c.placements[bi];
                injections.push((pl.core, CompartmentIdx(pl.compartment_offset + k as u32), value as i32));
            }
        }
        c.currents.push(ResolvedCurrent {
            label: sc.label.clone(),
            start: sc.start,
            stop: sc.stop,
            injections,
        });
    }
    Ok(())
}

impl Compiled {
    /// nengo-loihi's per-block utilization.
    pub fn block_utilization(&self) -> Vec<BlockUtilization> {
        let limits = block_limits(&self.spec);
        self.blocks
            .iter()
            .map(|b| BlockUtilization::of(&b.label, b.compartments.len(), &b.synapses, &b.axons, &limits))
            .collect()
    }
}
