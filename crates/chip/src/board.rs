//! The running board: cores in use, the spike router between them, host inputs, growth and reset.

use std::collections::HashMap;

use rayon::prelude::*;

use crate::config::BoardSpec;
use crate::core::{CoreRuntime, InputSpike, RoutedTarget, StepCounters};
use crate::error::{ChipError, Resource};
use crate::fixed::NOISE_DRAW_MAX;
use crate::ids::{
    AxonIdx, CompartmentIdx, CoreAddress, CoreSlot, HostSourceIdx, SynapseEntryIdx, SynapseGroupIdx,
};
use crate::image::{
    check_core, check_target, AxonTarget, BoardImage, CompartmentParams, CoreImage, CoreUsage, HostSource,
    InputAxon, SynapseEntry, SynapseGroup, SynapseRow,
};

/// When the host's spikes and currents given to [`Board::step`] for step t are integrated.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum HostInputTiming {
    /// In step t itself (the W benchmark: raster row t is delivered in step t).
    #[default]
    SameStep,
    /// In step t+1, exactly like a compartment spike emitted in step t (nengo-loihi's inputs:
    /// a source listed at step t is delivered during step t+1).
    NextStep,
}

/// How a board runs. Results never depend on `threads`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct BoardOptions {
    /// Worker threads for stepping cores in parallel; 0 = all available. Boards with fewer than
    /// `min_cores_per_thread * 2` cores in use run on the calling thread.
    pub threads: usize,
    /// Cores each worker should at least get before parallel stepping pays for its fork-join.
    pub min_cores_per_thread: usize,
    pub host_input_timing: HostInputTiming,
    /// Turn the first fixed-point wrap of a step into [`ChipError::Overflow`] (nengo-loihi's strict
    /// emulator). The step is completed before the error is returned.
    pub strict_overflow: bool,
    /// Seeds the per-core noise streams (with the core's global index).
    pub master_seed: u64,
    /// Skip the update of cores whose state is all zero and that get no input, bias or noise this
    /// step, and, within a core without delays or noise, of each compartment at rest with no bias
    /// and no input (the core keeps a list of its awake compartments while they are few).
    /// Bit-identical to not skipping (such a compartment stays at 0); on by default.
    pub skip_idle_cores: bool,
}

impl Default for BoardOptions {
    fn default() -> Self {
        BoardOptions {
            threads: 1,
            min_cores_per_thread: 2,
            host_input_timing: HostInputTiming::SameStep,
            strict_overflow: false,
            master_seed: 0,
            skip_idle_cores: true,
        }
    }
}

/// A spike the host sends straight to an input axon.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct AxonSpike {
    pub core: CoreSlot,
    pub axon: AxonIdx,
    pub atom: u16,
}

/// A current the host adds to a compartment's synaptic input q (before the 21-bit wrap).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct CurrentInjection {
    pub core: CoreSlot,
    pub compartment: CompartmentIdx,
    pub current: i32,
}

/// Recorded noise draws for one core's step: one draw (in -127..=127) per compartment; the draws of
/// compartments without noise are ignored. Used in the step they are given, whatever the timing.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct NoiseDraws {
    pub core: CoreSlot,
    pub draws: Vec<i32>,
}

/// What the host hands to one step. Spikes and currents obey [`BoardOptions::host_input_timing`].
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct HostInputs {
    pub source_spikes: Vec<HostSourceIdx>,
    pub axon_spikes: Vec<AxonSpike>,
    pub currents: Vec<CurrentInjection>,
    pub noise_draws: Vec<NoiseDraws>,
}

impl HostInputs {
    pub fn clear(&mut self) {
        self.source_spikes.clear();
        self.axon_spikes.clear();
        self.currents.clear();
        self.noise_draws.clear();
    }
}

/// Read-only view of one core's dynamic state after the last step.
#[derive(Debug, Clone, Copy)]
pub struct CoreStateView<'a> {
    pub u: &'a [i32],
    pub v: &'a [i32],
    /// Refractory counters after the step's decrement.
    pub refractory: &'a [u8],
    /// Compartments that spiked in the last step, ascending.
    pub spiked: &'a [CompartmentIdx],
    /// Spikes that reached this core's input axons in the last step (for learning engines).
    pub input_spikes: &'a [InputSpike],
}

/// A running board.
pub struct Board {
    pub(crate) spec: BoardSpec,
    pub(crate) options: BoardOptions,
    pub(crate) cores: Vec<CoreRuntime>,
    slot_by_address: HashMap<CoreAddress, u32>,
    pub(crate) host_sources: Vec<HostSource>,
    host_routes: Vec<Vec<RoutedTarget>>,
    pool: Option<rayon::ThreadPool>,
    pub(crate) time: u64,
    pub(crate) last: StepCounters,
    pub(crate) totals: StepCounters,
    pub(crate) pending_weight_writes: u64,
    draw_index: Vec<u32>,
    route_buf: Vec<RoutedTarget>,
}

const NO_DRAWS: u32 = u32::MAX;

impl Board {
    /// Builds a running board from an image. Every core is checked against `spec` (limits first)
    /// and every destination must exist. Memory is spent only on the cores in the image.
    pub fn new(spec: &BoardSpec, image: BoardImage, options: BoardOptions) -> Result<Self, ChipError> {
        let total = spec.total_cores();
        if image.cores.len() as u64 > total {
            return Err(ChipError::ResourceExhausted {
                object: format!("board `{}`", spec.name),
                resource: Resource::Cores,
                needed: image.cores.len() as u64,
                available: total,
            });
        }
        let mut usages = Vec::with_capacity(image.cores.len());
        let mut slot_by_address = HashMap::with_capacity(image.cores.len());
        for (i, core) in image.cores.iter().enumerate() {
            usages.push(check_core(spec, core)?);
            if slot_by_address.insert(core.address, i as u32).is_some() {
                return Err(ChipError::InvalidImage {
                    object: core.address.to_string(),
                    message: "appears twice in the image".to_owned(),
                });
            }
        }
        crate::image::check_targets(&image)?;
        let mut board = Board {
            spec: spec.clone(),
            options,
            cores: Vec::with_capacity(image.cores.len()),
            slot_by_address,
            host_sources: Vec::new(),
            host_routes: Vec::new(),
            pool: None,
            time: 0,
            last: StepCounters::default(),
            totals: StepCounters::default(),
            pending_weight_writes: 0,
            draw_index: Vec::new(),
            route_buf: Vec::new(),
        };
        let delay_limit = spec.chip.core.max_synaptic_delay;
        for (core, usage) in image.cores.into_iter().zip(usages) {
            let g = board.global_index(core.address);
            board.cores.push(CoreRuntime::new(core, usage, g, options.master_seed, delay_limit)?);
        }
        for i in 0..board.cores.len() {
            board.check_reward_outputs(&board.cores[i].image)?;
        }
        for i in 0..board.cores.len() {
            board.route_core(i);
        }
        for src in image.host_sources {
            let routes = src.destinations.iter().map(|t| board.route(t)).collect();
            board.host_sources.push(src);
            board.host_routes.push(routes);
        }
        board.draw_index = vec![NO_DRAWS; board.cores.len()];
        board.set_threads(options.threads)?;
        Ok(board)
    }

    fn global_index(&self, a: CoreAddress) -> u64 {
        a.chip.0 as u64 * self.spec.chip.cores_per_chip as u64 + a.core.0 as u64
    }

    fn route(&self, t: &AxonTarget) -> RoutedTarget {
        RoutedTarget { slot: self.slot_by_address[&t.core], spike: InputSpike { axon: t.axon, atom: t.atom } }
    }

    fn route_core(&mut self, i: usize) {
        let mut start = Vec::with_capacity(self.cores[i].image.output_axons.len() + 1);
        let mut targets = Vec::new();
        for outs in &self.cores[i].image.output_axons {
            start.push(targets.len() as u32);
            targets.extend(outs.iter().map(|t| self.route(t)));
        }
        start.push(targets.len() as u32);
        self.cores[i].out_start = start;
        self.cores[i].out_targets = targets;
        let rewards = self.cores[i]
            .image
            .reward_outputs
            .iter()
            .filter_map(|r| Some((r.compartment.0, *self.slot_by_address.get(&r.core)?, r.channel)))
            .collect();
        self.cores[i].reward_routes = rewards;
    }

    /// Every reward output of `image` must reach an existing channel of a core in use (or of
    /// `image` itself).
    fn check_reward_outputs(&self, image: &CoreImage) -> Result<(), ChipError> {
        for (k, r) in image.reward_outputs.iter().enumerate() {
            let channels = if r.core == image.address {
                Some(image.reward_channels)
            } else {
                self.slot_by_address.get(&r.core).map(|&s| self.cores[s as usize].image.reward_channels)
            };
            match channels {
                Some(n) if r.channel.0 < n => {}
                Some(n) => {
                    return Err(ChipError::InvalidImage {
                        object: image.address.to_string(),
                        message: format!(
                            "reward output {k}: {} has no reinforcement channel {} ({n} channels)",
                            r.core, r.channel.0
                        ),
                    })
                }
                None => {
                    return Err(ChipError::InvalidImage {
                        object: image.address.to_string(),
                        message: format!("reward output {k}: destination {} is not a core in use", r.core),
                    })
                }
            }
        }
        Ok(())
    }

    /// Changes the worker-thread count (0 = all available). Results do not depend on it.
    pub fn set_threads(&mut self, threads: usize) -> Result<(), ChipError> {
        self.options.threads = threads;
        let want = if threads == 0 { rayon::current_num_threads() } else { threads };
        self.pool = if want > 1 {
            Some(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(want)
                    .build()
                    .map_err(|e| ChipError::Internal(format!("cannot start {want} worker threads: {e}")))?,
            )
        } else {
            None
        };
        Ok(())
    }

    pub fn spec(&self) -> &BoardSpec {
        &self.spec
    }
    pub fn options(&self) -> &BoardOptions {
        &self.options
    }
    /// Changes the host-input timing from the next step on.
    pub fn set_host_input_timing(&mut self, timing: HostInputTiming) {
        self.options.host_input_timing = timing;
    }
    pub fn set_strict_overflow(&mut self, strict: bool) {
        self.options.strict_overflow = strict;
    }
    pub fn set_skip_idle_cores(&mut self, skip: bool) {
        self.options.skip_idle_cores = skip;
    }
    /// Steps computed so far (the last completed step; 0 before the first).
    pub fn time(&self) -> u64 {
        self.time
    }
    pub fn n_cores(&self) -> usize {
        self.cores.len()
    }
    pub fn slot(&self, address: CoreAddress) -> Option<CoreSlot> {
        self.slot_by_address.get(&address).map(|&s| CoreSlot(s))
    }
    pub fn address(&self, slot: CoreSlot) -> Option<CoreAddress> {
        self.cores.get(slot.index()).map(|c| c.address())
    }
    pub fn core_image(&self, slot: CoreSlot) -> Option<&CoreImage> {
        self.cores.get(slot.index()).map(|c| &c.image)
    }
    pub fn core_usage(&self, slot: CoreSlot) -> Option<CoreUsage> {
        self.cores.get(slot.index()).map(|c| c.usage)
    }
    pub fn host_sources(&self) -> &[HostSource] {
        &self.host_sources
    }
    /// The counters of the last step.
    pub fn last_counters(&self) -> StepCounters {
        self.last
    }
    /// The counters summed over every step since the board was built.
    /// Compartment updates the last step computed, over all cores: the work the idle skips left
    /// (a compartment at rest with no input and no bias costs none). Not a result: it depends on
    /// `skip_idle_cores`, which never changes what the board computes.
    pub fn last_compartments_visited(&self) -> u64 {
        self.cores.iter().map(|c| c.compartments_visited).sum()
    }

    pub fn total_counters(&self) -> StepCounters {
        self.totals
    }
    pub fn core_state(&self, slot: CoreSlot) -> Option<CoreStateView<'_>> {
        self.cores.get(slot.index()).map(|c| CoreStateView {
            u: &c.u,
            v: &c.v,
            refractory: &c.refractory,
            spiked: &c.spiked,
            input_spikes: &c.inbox_now,
        })
    }
    /// A hash of the whole dynamic state (u, v, refractory counters, accumulators, in-flight spikes,
    /// noise streams, time): equal hashes after equal steps prove determinism cheaply.
    pub fn state_hash(&self) -> u64 {
        let mut h = 0xcbf2_9ce4_8422_2325u64 ^ self.time;
        for c in &self.cores {
            c.hash_state(&mut h);
        }
        h
    }

    fn bad_input(&self, message: String) -> ChipError {
        ChipError::InvalidInput { step: self.time + 1, message }
    }

    fn check_axon_spike(&self, s: &AxonSpike) -> Result<(), ChipError> {
        let Some(core) = self.cores.get(s.core.index()) else {
            return Err(self.bad_input(format!(
                "axon spike to core slot {} (board has {})",
                s.core,
                self.cores.len()
            )));
        };
        match core.atoms_of(s.axon.index()) {
            None => Err(self.bad_input(format!(
                "axon spike to {} input axon {} ({} input axons)",
                core.address(),
                s.axon,
                core.axon_count()
            ))),
            Some(n) if s.atom >= n => Err(self.bad_input(format!(
                "axon spike to {} input axon {} atom {} ({n} atoms)",
                core.address(),
                s.axon,
                s.atom
            ))),
            Some(_) => Ok(()),
        }
    }

    /// Computes one step. Returns its counters; in strict mode, the first overflow as an error
    /// (after the step was completed). Host inputs are checked before anything changes.
    pub fn step(&mut self, inputs: &HostInputs) -> Result<StepCounters, ChipError> {
        // Check every input first so that a bad input changes nothing.
        for s in &inputs.source_spikes {
            if s.index() >= self.host_sources.len() {
                return Err(self.bad_input(format!(
                    "host source {s} does not exist ({} sources)",
                    self.host_sources.len()
                )));
            }
        }
        for s in &inputs.axon_spikes {
            self.check_axon_spike(s)?;
        }
        for c in &inputs.currents {
            let ok =
                self.cores.get(c.core.index()).is_some_and(|k| c.compartment.index() < k.n_compartments());
            if !ok {
                return Err(self.bad_input(format!(
                    "current injection into core slot {} compartment {} which does not exist",
                    c.core, c.compartment
                )));
            }
        }
        for d in &inputs.noise_draws {
            let Some(core) = self.cores.get(d.core.index()) else {
                return Err(
                    self.bad_input(format!("noise draws for core slot {} which does not exist", d.core))
                );
            };
            if d.draws.len() != core.n_compartments() {
                return Err(self.bad_input(format!(
                    "noise draws for {}: {} draws for {} compartments",
                    core.address(),
                    d.draws.len(),
                    core.n_compartments()
                )));
            }
            if let Some(x) = d.draws.iter().find(|x| x.unsigned_abs() > NOISE_DRAW_MAX as u32) {
                return Err(self.bad_input(format!(
                    "noise draw {x} for {}: allowed -{NOISE_DRAW_MAX}..={NOISE_DRAW_MAX}",
                    core.address()
                )));
            }
        }

        let step = self.time + 1;
        for c in self.cores.iter_mut() {
            std::mem::swap(&mut c.inbox_now, &mut c.inbox_next);
            c.inbox_next.clear();
            std::mem::swap(&mut c.currents_now, &mut c.currents_next);
            c.currents_next.clear();
        }
        let same_step = self.options.host_input_timing == HostInputTiming::SameStep;
        for s in &inputs.source_spikes {
            for r in &self.host_routes[s.index()] {
                let core = &mut self.cores[r.slot as usize];
                if same_step {
                    core.inbox_now.push(r.spike)
                } else {
                    core.inbox_next.push(r.spike)
                }
            }
        }
        for s in &inputs.axon_spikes {
            let core = &mut self.cores[s.core.index()];
            let spike = InputSpike { axon: s.axon, atom: s.atom };
            if same_step {
                core.inbox_now.push(spike)
            } else {
                core.inbox_next.push(spike)
            }
        }
        for c in &inputs.currents {
            let core = &mut self.cores[c.core.index()];
            let cur = (c.compartment.0, c.current);
            if same_step {
                core.currents_now.push(cur)
            } else {
                core.currents_next.push(cur)
            }
        }
        for (i, d) in inputs.noise_draws.iter().enumerate() {
            self.draw_index[d.core.index()] = i as u32;
        }

        let strict = self.options.strict_overflow;
        let skip = self.options.skip_idle_cores;
        let draw_index = &self.draw_index;
        let run = |(i, core): (usize, &mut CoreRuntime)| {
            let draws = match draw_index[i] {
                NO_DRAWS => None,
                k => Some(inputs.noise_draws[k as usize].draws.as_slice()),
            };
            core.step(step, draws, strict, skip);
        };
        let parallel = self.options.min_cores_per_thread.max(1) * 2 <= self.cores.len();
        match (&self.pool, parallel) {
            (Some(pool), true) => pool.install(|| self.cores.par_iter_mut().enumerate().for_each(run)),
            _ => self.cores.iter_mut().enumerate().for_each(run),
        }
        for d in &inputs.noise_draws {
            self.draw_index[d.core.index()] = NO_DRAWS;
        }

        // Route this step's spikes; they are integrated in the next step.
        let mut counters =
            StepCounters { host_weight_writes: self.pending_weight_writes, ..Default::default() };
        self.pending_weight_writes = 0;
        let mut buf = std::mem::take(&mut self.route_buf);
        buf.clear();
        let mut first_error = None;
        let mut reward_buf: Vec<(u32, crate::learning::RewardChannelIdx)> = Vec::new();
        for core in &self.cores {
            if first_error.is_none() {
                if let Some(e) = &core.learning_error {
                    first_error =
                        Some(ChipError::Internal(format!("learning engine of {}: {e}", core.address())));
                }
            }
            if !core.reward_routes.is_empty() && !core.spiked.is_empty() {
                for &(cx, slot, channel) in &core.reward_routes {
                    if core.spiked.binary_search(&CompartmentIdx(cx)).is_ok() {
                        reward_buf.push((slot, channel));
                    }
                }
            }
            counters.add(&core.counters);
            if first_error.is_none() && strict {
                first_error = core.overflow_error(step);
            }
            for cx in &core.spiked {
                let s = core.out_start[cx.index()] as usize;
                let e = core.out_start[cx.index() + 1] as usize;
                buf.extend_from_slice(&core.out_targets[s..e]);
            }
        }
        for r in &buf {
            self.cores[r.slot as usize].inbox_next.push(r.spike);
        }
        for (slot, channel) in reward_buf {
            if let Some(l) = self.cores[slot as usize].learning.as_deref_mut() {
                l.reward_next.push(channel);
            }
        }
        self.route_buf = buf;
        self.time = step;
        self.last = counters;
        self.totals.add(&counters);
        match first_error {
            Some(e) => Err(e),
            None => Ok(counters),
        }
    }

    /// Clears the dynamic state of every core (u, v, refractory counters, delayed input, in-flight
    /// spikes) and keeps weights, tables, noise streams and the step count.
    pub fn reset_state(&mut self) {
        for c in &mut self.cores {
            c.reset_state();
            if let Some(l) = c.learning.as_deref_mut() {
                l.reward_now.clear();
                l.reward_next.clear();
            }
        }
    }

    // ---- Growth (at a step boundary; existing state is kept) -------------------------------------

    /// Applies `change` to a copy of one core's image, checks the result against the chip config
    /// and only then installs it.
    pub(crate) fn modify_core<R>(
        &mut self,
        slot: CoreSlot,
        change: impl FnOnce(&mut CoreImage) -> Result<R, ChipError>,
    ) -> Result<R, ChipError> {
        let Some(core) = self.cores.get(slot.index()) else {
            return Err(ChipError::InvalidImage {
                object: format!("core slot {slot}"),
                message: format!("no such core ({} in use)", self.cores.len()),
            });
        };
        let _ = core;
        self.cores[slot.index()].sync_learned_into_image();
        let mut image = self.cores[slot.index()].image.clone();
        let result = change(&mut image)?;
        let usage = check_core(&self.spec, &image)?;
        self.check_outputs(&image)?;
        self.check_reward_outputs(&image)?;
        let core = &mut self.cores[slot.index()];
        let old_image = std::mem::replace(&mut core.image, image);
        let old_usage = std::mem::replace(&mut core.usage, usage);
        if let Err(e) = core.derive_tables() {
            // Put the old tables back so that a refused change changes nothing.
            core.image = old_image;
            core.usage = old_usage;
            core.derive_tables()?;
            return Err(e);
        }
        self.route_core(slot.index());
        Ok(result)
    }

    fn check_outputs(&self, image: &CoreImage) -> Result<(), ChipError> {
        let find = |a: CoreAddress| -> Option<&CoreImage> {
            if a == image.address {
                return Some(image);
            }
            self.slot_by_address.get(&a).map(|&s| &self.cores[s as usize].image)
        };
        for (i, outs) in image.output_axons.iter().enumerate() {
            for t in outs {
                check_target(&find, t, &format!("{} compartment {i}", image.address))?;
            }
        }
        Ok(())
    }

    /// Adds a core. Its output axons may point at itself or at cores already in use.
    pub fn add_core(&mut self, image: CoreImage) -> Result<CoreSlot, ChipError> {
        let total = self.spec.total_cores();
        if self.cores.len() as u64 >= total {
            return Err(ChipError::ResourceExhausted {
                object: format!("board `{}`", self.spec.name),
                resource: Resource::Cores,
                needed: self.cores.len() as u64 + 1,
                available: total,
            });
        }
        if self.slot_by_address.contains_key(&image.address) {
            return Err(ChipError::InvalidImage {
                object: image.address.to_string(),
                message: "is already in use".to_owned(),
            });
        }
        let usage = check_core(&self.spec, &image)?;
        self.check_outputs(&image)?;
        self.check_reward_outputs(&image)?;
        let slot = self.cores.len() as u32;
        let g = self.global_index(image.address);
        let address = image.address;
        let runtime = CoreRuntime::new(
            image,
            usage,
            g,
            self.options.master_seed,
            self.spec.chip.core.max_synaptic_delay,
        )?;
        self.slot_by_address.insert(address, slot);
        self.cores.push(runtime);
        self.route_core(slot as usize);
        self.draw_index.push(NO_DRAWS);
        Ok(CoreSlot(slot))
    }

    /// Appends compartments to a core (state 0) and returns the index of the first.
    pub fn add_compartments(
        &mut self,
        core: CoreSlot,
        params: &[CompartmentParams],
    ) -> Result<CompartmentIdx, ChipError> {
        let limit = self.spec.chip.core.max_compartments as u64;
        if let Some(c) = self.cores.get(core.index()) {
            let needed = c.n_compartments() as u64 + params.len() as u64;
            if needed > limit {
                return Err(ChipError::ResourceExhausted {
                    object: c.address().to_string(),
                    resource: Resource::Compartments,
                    needed,
                    available: limit,
                });
            }
        }
        self.modify_core(core, |img| {
            let first = CompartmentIdx(img.compartments.len() as u32);
            for p in params {
                img.push_compartment(*p);
            }
            Ok(first)
        })
    }

    pub fn add_synapse_group(
        &mut self,
        core: CoreSlot,
        group: SynapseGroup,
    ) -> Result<SynapseGroupIdx, ChipError> {
        self.modify_core(core, |img| {
            img.synapse_groups.push(group);
            Ok(SynapseGroupIdx(img.synapse_groups.len() as u32 - 1))
        })
    }

    pub fn add_synapse_entry(
        &mut self,
        core: CoreSlot,
        entry: SynapseEntry,
    ) -> Result<SynapseEntryIdx, ChipError> {
        self.modify_core(core, |img| {
            img.synapse_entries.push(entry);
            Ok(SynapseEntryIdx(img.synapse_entries.len() as u32 - 1))
        })
    }

    pub fn add_input_axon(&mut self, core: CoreSlot, axon: InputAxon) -> Result<AxonIdx, ChipError> {
        self.modify_core(core, |img| {
            img.input_axons.push(axon);
            Ok(AxonIdx(img.input_axons.len() as u32 - 1))
        })
    }

    /// Appends one synapse to row `atom` of an entry.
    pub fn add_synapse(
        &mut self,
        core: CoreSlot,
        entry: SynapseEntryIdx,
        atom: u16,
        target: u16,
        weight_mant: i16,
        delay: u8,
    ) -> Result<(), ChipError> {
        self.modify_core(core, |img| {
            let address = img.address;
            let row: &mut SynapseRow = img
                .synapse_entries
                .get_mut(entry.index())
                .and_then(|e| e.rows.get_mut(atom as usize))
                .ok_or_else(|| ChipError::InvalidImage {
                    object: address.to_string(),
                    message: format!("synapse entry {entry} atom {atom} does not exist"),
                })?;
            if delay != 0 && row.delays.is_empty() {
                row.delays = vec![0; row.targets.len()];
            }
            row.targets.push(target);
            row.weight_mant.push(weight_mant);
            if !row.delays.is_empty() {
                row.delays.push(delay);
            }
            Ok(())
        })
    }

    pub fn add_output_axon(
        &mut self,
        core: CoreSlot,
        compartment: CompartmentIdx,
        target: AxonTarget,
    ) -> Result<(), ChipError> {
        self.modify_core(core, |img| {
            let address = img.address;
            let outs =
                img.output_axons.get_mut(compartment.index()).ok_or_else(|| ChipError::InvalidImage {
                    object: address.to_string(),
                    message: format!("compartment {compartment} does not exist"),
                })?;
            outs.push(target);
            Ok(())
        })
    }

    pub fn add_host_source(&mut self, source: HostSource) -> Result<HostSourceIdx, ChipError> {
        let find = |a: CoreAddress| self.slot_by_address.get(&a).map(|&s| &self.cores[s as usize].image);
        let object = format!("host source {}", self.host_sources.len());
        for t in &source.destinations {
            check_target(&find, t, &object)?;
        }
        let routes = source.destinations.iter().map(|t| self.route(t)).collect();
        self.host_sources.push(source);
        self.host_routes.push(routes);
        Ok(HostSourceIdx(self.host_sources.len() as u32 - 1))
    }

    /// The weight mantissa of synapse `k` of row `atom` of `entry`, as delivery uses it now
    /// (including what the learning engine changed).
    pub fn synapse_weight(&self, core: CoreSlot, entry: SynapseEntryIdx, atom: u16, k: usize) -> Option<i16> {
        let c = self.cores.get(core.index())?;
        let flat = c.synapse_index(entry.index(), atom as usize, k)?;
        Some(c.weight_flat(flat))
    }

    /// The delay (steps) of synapse `k` of row `atom` of `entry`, as delivery uses it now.
    pub fn synapse_delay(&self, core: CoreSlot, entry: SynapseEntryIdx, atom: u16, k: usize) -> Option<u8> {
        let c = self.cores.get(core.index())?;
        let flat = c.synapse_index(entry.index(), atom as usize, k)?;
        Some(c.delay_flat(flat))
    }

    /// The learning tag of synapse `k` of row `atom` of `entry`; `None` unless a profile with
    /// tags (`t` or a `dt` rule) owns it.
    pub fn synapse_tag(&self, core: CoreSlot, entry: SynapseEntryIdx, atom: u16, k: usize) -> Option<i16> {
        let c = self.cores.get(core.index())?;
        let flat = c.synapse_index(entry.index(), atom as usize, k)?;
        c.learning.as_ref()?.tag_of(flat)
    }

    /// The learning engine of `profile` on a core (traces, clock), for reading.
    pub fn learning_engine(&self, core: CoreSlot, profile: u8) -> Option<&crate::learning::LearningEngine> {
        let l = self.cores.get(core.index())?.learning.as_ref()?;
        l.tables.get(usize::from(profile)).map(|t| &t.engine)
    }

    /// Copies learned weights and delays into every core image, so that [`Board::core_image`]
    /// shows them (growth does this by itself).
    pub fn sync_learned_weights(&mut self) {
        for c in &mut self.cores {
            c.sync_learned_into_image();
        }
    }

    fn learning_core(
        &mut self,
        core: CoreSlot,
        channel: crate::learning::RewardChannelIdx,
    ) -> Result<&mut crate::learning::runtime::CoreLearning, ChipError> {
        let step = self.time + 1;
        let Some(c) = self.cores.get_mut(core.index()) else {
            return Err(ChipError::InvalidInput {
                step,
                message: format!("core slot {core} does not exist"),
            });
        };
        let address = c.address();
        let channels = c.image.reward_channels;
        match c.learning.as_deref_mut() {
            Some(l) if channel.0 < channels => Ok(l),
            Some(_) => Err(ChipError::InvalidInput {
                step,
                message: format!(
                    "{address} has no reinforcement channel {} ({channels} channels)",
                    channel.0
                ),
            }),
            None => Err(ChipError::InvalidInput {
                step,
                message: format!("{address} has no learning profiles, so no reinforcement channels"),
            }),
        }
    }

    /// Sends a reward spike (r0) to reinforcement `channel` of a core; it arrives in the next
    /// step, like a compartment's spike (see [`CoreImage::reward_outputs`]).
    pub fn send_reward_spike(
        &mut self,
        core: CoreSlot,
        channel: crate::learning::RewardChannelIdx,
    ) -> Result<(), ChipError> {
        self.learning_core(core, channel)?.reward_next.push(channel);
        Ok(())
    }

    /// Sets reinforcement `channel`'s r1 to a graded `r1` (0..=127) for the learning epoch that
    /// contains the next step: the rules read it instead of the trace at that epoch's end, the
    /// trace itself runs on. A documented departure from Loihi 1 (the BMU's Bellman target).
    pub fn set_reward_trace(
        &mut self,
        core: CoreSlot,
        channel: crate::learning::RewardChannelIdx,
        r1: u8,
    ) -> Result<(), ChipError> {
        let step = self.time + 1;
        let max = crate::learning::TRACE_MAX;
        if r1 > max {
            return Err(ChipError::InvalidInput {
                step,
                message: format!("graded r1 = {r1}: allowed 0..={max}"),
            });
        }
        let l = self.learning_core(core, channel)?;
        for t in &mut l.tables {
            if channel.index() < t.engine.shape().n_reward_channels {
                t.engine
                    .set_reward_trace(channel, r1)
                    .map_err(|e| ChipError::Internal(format!("set_reward_trace: {e}")))?;
            }
        }
        Ok(())
    }

    /// A host weight write (counted in the next step's `host_weight_writes`); the weight is used
    /// from the next step on.
    pub fn set_synapse_weight(
        &mut self,
        core: CoreSlot,
        entry: SynapseEntryIdx,
        atom: u16,
        k: usize,
        weight_mant: i16,
    ) -> Result<(), ChipError> {
        let Some(c) = self.cores.get_mut(core.index()) else {
            return Err(ChipError::InvalidImage {
                object: format!("core slot {core}"),
                message: "no such core".to_owned(),
            });
        };
        if !(crate::image::WEIGHT_MANT_MIN..=crate::image::WEIGHT_MANT_MAX).contains(&weight_mant) {
            return Err(ChipError::InvalidImage {
                object: c.address().to_string(),
                message: format!(
                    "weight_mant = {weight_mant}: allowed {}..={}",
                    crate::image::WEIGHT_MANT_MIN,
                    crate::image::WEIGHT_MANT_MAX
                ),
            });
        }
        let Some(flat) = c.synapse_index(entry.index(), atom as usize, k) else {
            return Err(ChipError::InvalidImage {
                object: c.address().to_string(),
                message: format!("synapse entry {entry} atom {atom} synapse {k} does not exist"),
            });
        };
        c.image.synapse_entries[entry.index()].rows[atom as usize].weight_mant[k] = weight_mant;
        c.set_weight_flat(flat, weight_mant);
        self.pending_weight_writes += 1;
        Ok(())
    }
}
