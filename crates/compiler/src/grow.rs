//! Growing a placed, running block in place: more neurons for an existing population on the core
//! it already occupies, without moving or re-initialising anything.
//!
//! The grown population is discretized again at its new size (with stand-ins for its inputs, as a
//! spawn does). Growth in place is accepted only when that gives the existing neurons exactly the
//! integers they already have (compartment parameters, synapse formats and weights), so a block
//! grown before step 0 is bit-identical to the population compiled at its final size. The new
//! neurons' compartments are appended after the block's last compartment, so the block must be
//! the last one on its core (always so under every allocator but `pack`).
//!
//! Visibility rule (as for every growth): applied after step t, the new compartments exist from
//! step t+1 on with u = v = 0; every spike delivered to the population's input axons from step t+1
//! on reaches them, including spikes emitted by existing neurons in step t (in flight at the
//! boundary), but not input already held in the core's delay line; their own spikes are routed
//! from step t+1 on.

use std::collections::BTreeMap;
use std::ops::Range;

use chip::{
    AxonIdx, AxonTarget, CompartmentIdx, CoreAddress, InputAxon, Resource, RowExtension, SynapseEntry,
};
use serde::Serialize;

use crate::allocate::{chip_format, engine_rule, BlockNeeds};
use crate::block::{Compartments, Synapse};
use crate::compile::{
    compartment_params, discretize_model, entry_rows, utilization_text, CompileError, ResolvedCurrent,
};
use crate::lower::lower;
use crate::network::{Input, InputKind, Network, Neuron, PerNeuron, Weights};
use crate::spawn::{empty_needs, Live};

/// What [`Live::grow`] added.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GrowReport {
    /// Takes effect from this step on.
    pub first_step: u64,
    pub population: String,
    pub block: String,
    pub core: CoreAddress,
    /// The new neurons (indices in the population).
    pub neurons: Range<usize>,
    /// Their compartments on `core`.
    pub compartments: Range<u32>,
}

fn invalid(object: impl Into<String>, message: impl Into<String>) -> CompileError {
    CompileError::Invalid { object: object.into(), message: message.into() }
}

fn internal(e: impl std::fmt::Display) -> CompileError {
    CompileError::Internal(format!("the board refused a growth the compiler had checked: {e}"))
}

/// What to spawn instead when a block cannot grow in place.
const SPAWN_INSTEAD: &str =
    "spawn the extra neurons as a new population with `Live::spawn` (placed on a core with room)";

/// The first `n` compartments of `grown` equal `old` (and the core-wide settings agree).
fn same_compartments(old: &Compartments, grown: &Compartments, n: usize) -> Option<&'static str> {
    let fields: [(&'static str, bool); 12] = [
        ("decay_u", old.decay_u[..] == grown.decay_u[..n]),
        ("decay_v", old.decay_v[..] == grown.decay_v[..n]),
        ("vth_mant", old.vth_mant[..] == grown.vth_mant[..n]),
        ("bias_mant", old.bias_mant[..] == grown.bias_mant[..n]),
        ("bias_exp", old.bias_exp[..] == grown.bias_exp[..n]),
        ("refract_delay", old.refract_delay[..] == grown.refract_delay[..n]),
        ("enable_noise", old.enable_noise[..] == grown.enable_noise[..n]),
        ("vmin", old.vmin == grown.vmin),
        ("vmax", old.vmax == grown.vmax),
        ("noise_exp", old.noise_exp == grown.noise_exp),
        ("noise_mant_offset", old.noise_mant_offset == grown.noise_mant_offset),
        ("noise_at_membrane", old.noise_at_membrane == grown.noise_at_membrane),
    ];
    fields.iter().find(|(_, same)| !same).map(|(field, _)| *field)
}

/// Whether synapse group `grown` is `old` with synapses onto new compartments (index >= `n`)
/// appended to its rows, in the same chip format. Returns what differs.
fn same_synapse(old: &Synapse, grown: &Synapse, n: usize) -> Option<String> {
    let format = |s: &Synapse| chip_format(s, engine_rule(s).map(|_| 0));
    if old.label != grown.label || old.n_axons != grown.n_axons || old.entries.len() != grown.entries.len() {
        return Some(format!("synapse '{}' changes shape", old.label));
    }
    if format(old) != format(grown)
        || old.delay != grown.delay
        || old.axon_to_weight_map != grown.axon_to_weight_map
    {
        return Some(format!("synapse '{}' changes its format (weight exponent or widths)", old.label));
    }
    for (e, (a, b)) in old.entries.iter().zip(&grown.entries).enumerate() {
        if a.n_atoms != b.n_atoms || b.n_targets < a.n_targets {
            return Some(format!("synapse '{}' entry {e} changes shape", old.label));
        }
        for atom in 0..a.n_atoms {
            let (wa, wb) = (a.atom_weights(atom), b.atom_weights(atom));
            let (ia, ib) = (a.atom_indices(atom), b.atom_indices(atom));
            if wa != &wb[..wa.len()]
                || ia != &ib[..ia.len()]
                || ib[ia.len()..].iter().any(|&j| (j as usize) < n)
            {
                return Some(format!("synapse '{}' changes the weights of existing neurons", old.label));
            }
        }
    }
    None
}

/// Synapse-memory bits of `entries` weights of synapse `s` on a core.
fn entry_bits(spec: &chip::BoardSpec, s: &Synapse, n_weights: usize) -> u64 {
    let f = chip_format(s, engine_rule(s).map(|_| 0));
    spec.chip.core.synapse_entry_bits(n_weights as u64, f.bits_per_synapse())
}

/// An outgoing connection's new rows on its target core, for each new neuron.
struct OutgoingGrowth {
    target_block: usize,
    target_synapse: usize,
    rows: Vec<chip::SynapseRow>,
}

impl Live {
    /// Adds `n_new` neurons to the running population `population` on the core its block already
    /// occupies, at the current step boundary (see the module docs for the visibility rule).
    ///
    /// The population must be one block (not split), the last block on its core, with scalar
    /// (`PerNeuron::All`) bias and gain, and every connection into or out of it must be
    /// `Weights::All` (which says what the new neurons get) and not recurrent. Compiled at the new
    /// size, the existing neurons must keep their integers. Running out of the core is
    /// [`CompileError::ResourceExhausted`] naming the resource, needed vs available, the label and
    /// the utilization; nothing changes then, and the caller can spawn the extra neurons as a new
    /// population on another core with [`Live::spawn`].
    pub fn grow(&mut self, population: &str, n_new: usize) -> Result<GrowReport, CompileError> {
        let obj = format!("population '{population}'");
        let Some(&p) = self.population_of.get(population) else {
            return Err(invalid(obj, "is not a population of the running network"));
        };
        if n_new == 0 {
            return Err(invalid(obj, "grow by at least 1 neuron"));
        }
        let blocks = &self.blocks_of[&p];
        if blocks.len() != 1 {
            return Err(invalid(
                obj,
                format!(
                    "was split over {} blocks; only an unsplit block grows in place: {SPAWN_INSTEAD}",
                    blocks.len()
                ),
            ));
        }
        let bi = blocks[0];
        let spec = self.compiled.spec.clone();
        let placement = self.compiled.placements[bi];
        let core = placement.core;
        let ci = self.compiled.alloc.block_core[bi];
        let block_label = self.compiled.blocks[bi].label.clone();
        let n_old = self.compiled.blocks[bi].compartments.len();
        let exhausted = |live: &Live, core_index: usize, resource: Resource, needed: u64, available: u64| {
            let acct = &live.compiled.alloc.cores[core_index];
            CompileError::ResourceExhausted {
                object: format!("{obj} (block '{block_label}' on core {}, growing by {n_new})", acct.address),
                resource,
                needed,
                available,
                utilization: format!(
                    "{}; core {}: {} of {} compartments",
                    utilization_text(&live.compiled.alloc, &spec),
                    acct.address,
                    acct.compartments,
                    spec.chip.core.max_compartments
                ),
            }
        };
        // Compartments first, before anything is allocated for the new neurons.
        let limit = u64::from(spec.chip.core.max_compartments);
        let needed = self.compiled.alloc.cores[ci].compartments.saturating_add(n_new as u64);
        if needed > limit {
            return Err(exhausted(self, ci, Resource::Compartments, needed, limit));
        }
        if self.core_blocks.get(&core).and_then(|v| v.last()).map(|&(_, b)| b) != Some(bi) {
            return Err(invalid(
                obj,
                format!("block '{block_label}' is not the last block on core {core} (pack put another block after it), so it cannot grow in place: {SPAWN_INSTEAD}"),
            ));
        }

        // The population at its new size with stand-ins for its inputs, lowered and discretized.
        let pop = &self.net.populations[p];
        let scalar = |x: &PerNeuron| matches!(x, PerNeuron::All(_));
        let scalar_params = match &pop.neuron {
            Neuron::Lif(l) => scalar(&l.bias) && scalar(&l.gain),
            Neuron::Relu(r) | Neuron::NonSpiking(r) => scalar(&r.bias) && scalar(&r.gain),
            Neuron::Raw(_) => true,
        };
        if !scalar_params {
            return Err(invalid(
                obj,
                format!(
                    "has per-neuron bias or gain, which do not say what new neurons get: {SPAWN_INSTEAD}"
                ),
            ));
        }
        let mut mini = Network::new(&self.net.name);
        mini.dt = self.net.dt;
        let mut grown_pop = pop.clone();
        grown_pop.n_neurons = n_old + n_new;
        mini.populations.push(grown_pop);
        for c in &self.net.connections {
            if c.pre != population && c.post != population {
                continue;
            }
            let cobj = || format!("connection '{}'", c.label());
            if c.pre == c.post {
                return Err(invalid(
                    cobj(),
                    format!("is recurrent; '{population}' cannot grow in place: {SPAWN_INSTEAD}"),
                ));
            }
            if !matches!(c.weights, Weights::All(_)) {
                return Err(invalid(
                    cobj(),
                    format!("has per-synapse weights, which do not say what new neurons of '{population}' get; only Weights::All connections extend: {SPAWN_INSTEAD}"),
                ));
            }
            if c.post == population {
                if !mini.inputs.iter().any(|i| i.label == c.pre) {
                    let n = match self.population_of.get(&c.pre) {
                        Some(&q) => self.net.populations[q].n_neurons,
                        None => self.net.inputs.iter().find(|i| i.label == c.pre).map_or(0, |i| i.n_outputs),
                    };
                    mini.inputs.push(Input { label: c.pre.clone(), n_outputs: n, kind: InputKind::Host });
                }
                mini.connections.push(c.clone());
            }
        }
        for inp in &self.net.inputs {
            if matches!(&inp.kind, InputKind::Current { target, .. } if target == population) {
                mini.inputs.push(inp.clone());
            }
        }
        let model = lower(&mini).map_err(|e| invalid(e.object, e.message))?;
        let (mut discretized, mut infos, warnings) = discretize_model(&model)?;
        let (Some(grown), Some(info)) = (discretized.pop(), infos.pop()) else {
            return Err(CompileError::Internal(format!("{obj}: the grown population lowered to no block")));
        };
        let old = &self.compiled.blocks[bi];
        if let Some(field) = same_compartments(&old.compartments, &grown.compartments, n_old) {
            return Err(invalid(
                obj,
                format!("compiled at {} neurons, its existing neurons would get a different {field}, so it cannot grow in place: {SPAWN_INSTEAD}", n_old + n_new),
            ));
        }
        if old.synapses.len() != grown.synapses.len() {
            return Err(CompileError::Internal(format!(
                "{obj}: {} synapse groups on the board, {} at the new size",
                old.synapses.len(),
                grown.synapses.len()
            )));
        }
        for (os, gs) in old.synapses.iter().zip(&grown.synapses) {
            if let Some(what) = same_synapse(os, gs, n_old) {
                return Err(invalid(
                    obj,
                    format!(
                        "compiled at {} neurons, {what}, so it cannot grow in place: {SPAWN_INSTEAD}",
                        n_old + n_new
                    ),
                ));
            }
        }
        // Outgoing connections: each new neuron gets a copy of the first pre neuron's entry.
        let mut outgoing = Vec::new();
        for a in &old.axons {
            let (t, si) = (a.target.block.0, a.target.synapse);
            let target = &self.compiled.blocks[t].synapses[si];
            if a.compartment_map.is_some() || target.axon_to_weight_map.is_some() || target.entries.is_empty()
            {
                return Err(invalid(
                    format!("connection '{}'", a.label),
                    format!("its axons are mapped, so new neurons of '{population}' cannot join it: {SPAWN_INSTEAD}"),
                ));
            }
            let rows = entry_rows(
                target,
                0,
                &format!("block '{}' synapse '{}'", self.compiled.blocks[t].label, target.label),
            )?;
            outgoing.push(OutgoingGrowth { target_block: t, target_synapse: si, rows });
        }
        let params =
            (n_old..n_old + n_new).map(|i| compartment_params(&grown, i)).collect::<Result<Vec<_>, _>>()?;
        let mut row_growth: Vec<(usize, usize, usize, Vec<chip::SynapseRow>)> = Vec::new();
        for (si, (os, gs)) in old.synapses.iter().zip(&grown.synapses).enumerate() {
            for e in 0..gs.entries.len() {
                let rows = entry_rows(gs, e, &format!("block '{block_label}' synapse '{}'", gs.label))?;
                row_growth.push((si, e, os.entries[e].n_targets, rows));
            }
        }

        // ---- Accounting, journaled: a shortfall changes nothing.
        let mut needs: BTreeMap<usize, BlockNeeds> = BTreeMap::new();
        {
            let n =
                needs.entry(ci).or_insert_with(|| empty_needs(&self.compiled.alloc.cores[ci], &block_label));
            n.compartments = n_new as u64;
            for i in n_old..n_old + n_new {
                let c = &grown.compartments;
                n.compartment_configs.insert((
                    c.decay_u[i],
                    c.decay_v[i],
                    c.refract_delay[i],
                    c.enable_noise[i],
                ));
                n.thresholds.insert(c.vth_mant[i]);
            }
            for (os, gs) in old.synapses.iter().zip(&grown.synapses) {
                for (a, b) in os.entries.iter().zip(&gs.entries) {
                    n.synapse_bits += entry_bits(&spec, gs, b.len()) - entry_bits(&spec, os, a.len());
                }
            }
            n.output_axons = old.axons.iter().map(|a| (a.slots_per_axon * n_new) as u64).sum();
        }
        for g in &outgoing {
            let cj = self.compiled.alloc.block_core[g.target_block];
            let target = &self.compiled.blocks[g.target_block].synapses[g.target_synapse];
            let n =
                needs.entry(cj).or_insert_with(|| empty_needs(&self.compiled.alloc.cores[cj], &block_label));
            n.input_axons += n_new as u64;
            n.synapse_bits += n_new as u64 * entry_bits(&spec, target, target.entries[0].len());
        }
        let mut checkpoint = self.compiled.alloc.checkpoint();
        for (&core_index, n) in &needs {
            if let Some(s) = self.compiled.alloc.cores[core_index].shortfall(n, &spec) {
                self.compiled.alloc.rollback(checkpoint);
                return Err(exhausted(self, core_index, s.resource, s.needed, s.available));
            }
            self.compiled.alloc.save_core(&mut checkpoint, core_index);
            let acct = &mut self.compiled.alloc.cores[core_index];
            let blocks = std::mem::take(&mut acct.blocks);
            acct.add(usize::MAX, n);
            acct.blocks = blocks;
        }

        // ---- Apply to the board.
        let first_step = self.board.time() + 1;
        let slot = self.slots[&core];
        let first = self.board.add_compartments(slot, &params).map_err(internal)?;
        let expected = placement.compartment_offset + n_old as u32;
        if first.0 != expected {
            return Err(CompileError::Internal(format!(
                "{obj}: new compartments start at {} on core {core}, expected {expected}",
                first.0
            )));
        }
        let new_range = first.0..first.0 + n_new as u32;
        let mut extensions = Vec::new();
        for (si, e, old_len, rows) in row_growth {
            let entry = self.entry_index(bi, si, e);
            for (atom, row) in rows.into_iter().enumerate() {
                let delays = if row.delays.is_empty() { Vec::new() } else { row.delays[old_len..].to_vec() };
                extensions.push(RowExtension {
                    entry,
                    atom: atom as u16,
                    targets: row.targets[old_len..].to_vec(),
                    weight_mant: row.weight_mant[old_len..].to_vec(),
                    delays,
                });
            }
        }
        if !extensions.is_empty() {
            self.board.extend_synapse_rows(slot, &extensions).map_err(internal)?;
        }
        let mut outputs = Vec::new();
        for g in outgoing {
            let (t, si) = (g.target_block, g.target_synapse);
            let target_core = self.compiled.placements[t].core;
            let target_slot = self.slots[&target_core];
            let entry0 = self.entry_index(t, si, 0);
            let img = self
                .board
                .core_image(target_slot)
                .ok_or_else(|| CompileError::Internal(format!("core {target_core} is not on the board")))?;
            let group = img.synapse_entries[entry0.index()].group;
            let base = img.input_axons[self.compiled.axon_bases[&(t, si)] as usize].compartment_base;
            let entries = (0..n_new).map(|_| SynapseEntry { group, rows: g.rows.clone() }).collect();
            let first_entry = self.board.add_synapse_entries(target_slot, entries).map_err(internal)?;
            let axons = (0..n_new as u32)
                .map(|k| InputAxon {
                    entry: chip::SynapseEntryIdx(first_entry.0 + k),
                    compartment_base: base,
                })
                .collect();
            let first_axon = self.board.add_input_axons(target_slot, axons).map_err(internal)?;
            for k in 0..n_new as u32 {
                outputs.push((
                    CompartmentIdx(first.0 + k),
                    AxonTarget { core: target_core, axon: AxonIdx(first_axon.0 + k), atom: 0 },
                ));
            }
            let synapse = &mut self.compiled.blocks[t].synapses[si];
            let contiguous = synapse.entries.len();
            let appended = self.appended_entries.entry((t, si)).or_insert((contiguous, Vec::new()));
            appended.1.extend((0..n_new as u32).map(|k| first_entry.0 + k));
            synapse.n_axons += n_new;
            let copy = synapse.entries[0].clone();
            synapse.entries.extend(std::iter::repeat_n(copy, n_new));
        }
        if !outputs.is_empty() {
            self.board.add_output_axons(slot, &outputs).map_err(internal)?;
        }
        let channels: Vec<(CoreAddress, u32)> = self
            .reward_channel_of
            .iter()
            .filter(|((_, label), _)| label == population)
            .map(|((target, _), &ch)| (*target, ch))
            .collect();
        for (target, channel) in channels {
            self.add_reward_outputs(core, new_range.clone(), target, channel)?;
        }

        // ---- Bookkeeping.
        self.grow_currents(population, &info, core, new_range.clone(), n_old);
        let block = &mut self.compiled.blocks[bi];
        block.compartments = grown.compartments;
        for (s, gs) in block.synapses.iter_mut().zip(grown.synapses) {
            s.entries = gs.entries;
        }
        for a in &mut block.axons {
            a.n_axons += n_new;
        }
        self.compiled.infos[bi] = info;
        self.compiled.origins[bi].stop += n_new;
        self.net.populations[p].n_neurons += n_new;
        for (probe, resolved) in self.net.probes.iter().zip(self.compiled.probes.iter_mut()) {
            if probe.target == population && probe.neurons.is_none() {
                resolved
                    .compartments
                    .extend((0..n_new).map(|k| (n_old + k, core, CompartmentIdx(first.0 + k as u32))));
            }
        }
        for w in warnings {
            if !self.compiled.warnings.contains(&w) {
                self.compiled.warnings.push(w);
            }
        }
        Ok(GrowReport {
            first_step,
            population: population.to_owned(),
            block: block_label,
            core,
            neurons: n_old..n_old + n_new,
            compartments: new_range,
        })
    }

    /// The board index of entry `e` of synapse `si` of block `bi` (entries appended by growth
    /// are not contiguous with the compiled ones).
    fn entry_index(&self, bi: usize, si: usize, e: usize) -> chip::SynapseEntryIdx {
        match self.appended_entries.get(&(bi, si)) {
            Some((contiguous, appended)) if e >= *contiguous => {
                chip::SynapseEntryIdx(appended[e - contiguous])
            }
            _ => chip::SynapseEntryIdx(self.compiled.entry_bases[&(bi, si)] + e as u32),
        }
    }

    /// Step currents into the population reach its new compartments too, scaled as the
    /// discretizer scaled the bias of the grown block.
    fn grow_currents(
        &mut self,
        population: &str,
        info: &Option<crate::discretize::DiscretizeInfo>,
        core: CoreAddress,
        new_range: Range<u32>,
        n_old: usize,
    ) {
        let Some(info) = info else { return };
        for cur in &mut self.compiled.currents {
            let Some(InputKind::Current { amplitude, .. }) = self
                .net
                .inputs
                .iter()
                .find(|i| i.label == cur.label)
                .map(|i| &i.kind)
                .filter(|k| matches!(k, InputKind::Current { target, .. } if target == population))
            else {
                continue;
            };
            add_injections(cur, *amplitude, info, core, new_range.clone(), n_old);
        }
    }
}

fn add_injections(
    cur: &mut ResolvedCurrent,
    amplitude: f64,
    info: &crate::discretize::DiscretizeInfo,
    core: CoreAddress,
    new_range: Range<u32>,
    n_old: usize,
) {
    for (k, cx) in new_range.enumerate() {
        let scale = if info.b_scale.len() == 1 { info.b_scale[0] } else { info.b_scale[n_old + k] };
        let value = crate::numeric::round_f64(amplitude * scale);
        cur.injections.push((core, CompartmentIdx(cx), value as i32));
    }
}
