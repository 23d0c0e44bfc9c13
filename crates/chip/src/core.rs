//! One core at run time: the image's tables flattened for speed, and the dynamic state.
//!
//! The flat tables are derived from the core's [`CoreImage`], which stays the source of truth;
//! growth rebuilds them without touching u, v, refractory counters or in-flight input.

use crate::error::{ChipError, OverflowKind};
use crate::fixed::{
    decay, keep_u, keep_v, noise_value, wrap_q, wrap_u, DECAY_BITS, Q_BITS, U_BITS, VTH_EXP,
    WEIGHT_EXP_OFFSET,
};
use crate::ids::{AxonIdx, CompartmentIdx, CoreAddress};
use crate::image::{CoreImage, CoreUsage};
use crate::learning::runtime::{CoreLearning, FlatTables};
use crate::learning::RewardChannelIdx;
use crate::prng::CorePrng;

/// The per-compartment idle skip visits a list of awake compartments while at most
/// 1/`AWAKE_LIST_MAX_FRACTION_INV` of the core is awake; above that the plain loop over every
/// compartment is cheaper (it vectorises, the list does not).
pub(crate) const AWAKE_LIST_MAX_FRACTION_INV: usize = 4;
/// After a plain update the list is rebuilt only when at most 1/`AWAKE_LIST_REBUILD_FRACTION_INV`
/// of the core is awake, so that a core near the threshold does not flip between the two every step.
pub(crate) const AWAKE_LIST_REBUILD_FRACTION_INV: usize = 8;

/// A step may accumulate in 32 bits (the narrow path) when the largest input it can deliver to any
/// one compartment is below this: the sum is then exact, so the 21-bit wrap of q and its overflow
/// count are the same as in 64 bits.
const NARROW_ACCUMULATOR_LIMIT: u64 = 1 << 31;
/// The narrow compartment kernel keeps u2 = u + bias exact in 32 bits while every |bias| is below
/// this (|u| <= 2^23, so |u + bias| < 2^30).
const NARROW_BIAS_LIMIT: i64 = 1 << 29;
/// Largest |weight mantissa| a synapse can hold: the image check, host writes and every learning
/// rule keep weights in `WEIGHT_MANT_MIN..=WEIGHT_MANT_MAX`.
const WEIGHT_MANT_ABS_MAX: u64 = crate::image::WEIGHT_MANT_MIN.unsigned_abs() as u64;

/// A spike arriving at an input axon of a core.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub struct InputSpike {
    pub axon: AxonIdx,
    pub atom: u16,
}

/// Counters of one step (or, summed, of a run).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct StepCounters {
    /// Compartment spikes emitted.
    pub spikes: u64,
    /// Synapses that delivered a current (one per synapse of every delivered axon row).
    pub synaptic_events: u64,
    /// Input spikes that reached an input axon (host and compartment spikes).
    pub axon_spikes: u64,
    /// Wraps of the 21-bit synaptic accumulator.
    pub overflow_q: u64,
    /// Wraps of the 23-bit current u.
    pub overflow_u: u64,
    /// Wraps of the 23-bit u2 = u + bias (+ membrane noise).
    pub overflow_u2: u64,
    /// Synapse weights written by the host between steps.
    pub host_weight_writes: u64,
    /// Plastic-synapse updates the learning engines applied (synapses whose rules ran at the end
    /// of a learning epoch; gated-off synapses are skipped and not counted).
    pub learning_updates: u64,
}

impl StepCounters {
    pub fn add(&mut self, o: &StepCounters) {
        self.spikes += o.spikes;
        self.synaptic_events += o.synaptic_events;
        self.axon_spikes += o.axon_spikes;
        self.overflow_q += o.overflow_q;
        self.overflow_u += o.overflow_u;
        self.overflow_u2 += o.overflow_u2;
        self.host_weight_writes += o.host_weight_writes;
        self.learning_updates += o.learning_updates;
    }
}

/// A routed output-axon destination: the destination's slot instead of its address.
#[derive(Debug, Clone, Copy)]
pub(crate) struct RoutedTarget {
    pub slot: u32,
    pub spike: InputSpike,
}

pub(crate) struct CoreRuntime {
    pub image: CoreImage,
    pub usage: CoreUsage,
    pub global_index: u64,
    // Compartment parameters, decoded.
    keep_u: Vec<i32>,
    keep_v: Vec<i32>,
    bias: Vec<i64>,
    /// `bias` in 32 bits, filled only when `narrow_bias_ok`.
    bias_narrow: Vec<i32>,
    /// Every |bias| is below `NARROW_BIAS_LIMIT`, so the narrow compartment kernel applies.
    narrow_bias_ok: bool,
    /// The parameters all compartments share, if they do (the narrow kernel keeps them in registers).
    uniform: Option<UniformParams>,
    vth: Vec<i32>,
    refract: Vec<u8>,
    noise_enabled: Vec<bool>,
    any_noise: bool,
    has_bias: bool,
    // Synapse tables, flattened.
    axon_row0: Vec<u32>,
    axon_n_atoms: Vec<u16>,
    axon_base: Vec<i32>,
    entry_row0: Vec<u32>,
    row_start: Vec<u32>,
    row_shift: Vec<u8>,
    /// Per row: the most it can add to one compartment's q in one delivery (row length times the
    /// largest weight magnitude, shifted), for the narrow-accumulator bound.
    row_input_bound: Vec<u64>,
    /// The largest `row_input_bound`: when the inbox times this fits, no per-row sum is needed.
    max_row_input_bound: u64,
    syn_target: Vec<u16>,
    pub(crate) syn_weight: Vec<i16>,
    /// `syn_weight` in 8 bits for delivery, when the core has no learning and every weight fits
    /// (else empty): a 3-byte synapse instead of 4 is a quarter less memory traffic on big boards.
    /// Kept equal to `syn_weight` by `refresh_compact_weights` and `set_weight_flat`.
    syn_weight_compact: Vec<i8>,
    pub(crate) syn_delay: Vec<u8>,
    // Output axons, flattened and routed.
    pub out_start: Vec<u32>,
    pub out_targets: Vec<RoutedTarget>,
    // Dynamic state.
    pub u: Vec<i32>,
    pub v: Vec<i32>,
    pub refractory: Vec<u8>,
    /// Dendritic accumulator ring: `ring_len` slots of `n` accumulators; step t reads slot t % ring_len.
    pub(crate) ring: Vec<i64>,
    pub(crate) ring_len: usize,
    /// The 32-bit accumulators of the narrow path (no delays, bounded input): written and consumed
    /// within one step, so all zero between steps and not part of the state. `n + TARGET_WINDOW`
    /// long: see `TARGET_WINDOW`.
    acc_narrow: Vec<i32>,
    /// This step's narrow accumulators hold their sums shifted right by this (0, or the core's
    /// common weight shift: see `uniform_row_shift`); the update shifts them back.
    narrow_shift: u32,
    /// The weight shift every row of the core shares, if they do. Then a narrow step without host
    /// currents adds plain mantissas and shifts the sum once per compartment, which is exact
    /// (no 32-bit overflow: the bound includes the shift) and saves a shift per synaptic event.
    uniform_row_shift: Option<u8>,
    pub prng: CorePrng,
    noise_buf: Vec<i64>,
    spike_flags: Vec<u8>,
    pub spiked: Vec<CompartmentIdx>,
    pub inbox_now: Vec<InputSpike>,
    pub inbox_next: Vec<InputSpike>,
    pub currents_now: Vec<(u32, i32)>,
    pub currents_next: Vec<(u32, i32)>,
    pub counters: StepCounters,
    pub first_overflow: Option<(CompartmentIdx, OverflowKind)>,
    /// The step the next call of `step` computes (used to re-home delayed input when the ring grows).
    pub(crate) next_step_hint: u64,
    /// All of u, v and the refractory counters are 0 (and, with no bias or noise, stay 0 without input).
    pub(crate) at_rest: bool,
    /// Per-compartment idle skip (idle skip on, no delays, no noise): when `awake_list.valid`, every
    /// compartment outside the list has u = v = 0, no refractory count, no bias and no input, so its
    /// update would leave it unchanged and silent.
    /// Derived state: anything that changes the tables or the dynamic state from outside the step
    /// clears `awake_list.valid`, and the next plain update rebuilds the list.
    awake_list: AwakeList,
    /// Compartments with a non-zero bias (never asleep).
    n_biased: usize,
    /// Compartments the last update visited (all of them, or the awake list): work, not a result.
    pub(crate) compartments_visited: u64,
    /// The learning engines of this core; `None` (and no cost) without learning profiles.
    pub learning: Option<Box<CoreLearning>>,
    /// Largest delay a learning rule may give a synapse (the chip's `max_synaptic_delay`).
    learning_delay_limit: u8,
    /// The first learning-engine failure of the last step (a bug: views are built by the chip).
    pub learning_error: Option<String>,
    /// Per reward output: (compartment, destination slot, channel), resolved by the board.
    pub reward_routes: Vec<(u32, u32, RewardChannelIdx)>,
}

impl CoreRuntime {
    pub fn new(
        image: CoreImage,
        usage: CoreUsage,
        global_index: u64,
        master_seed: u64,
        max_synaptic_delay: u32,
    ) -> Result<Self, ChipError> {
        let mut rt = CoreRuntime {
            image,
            usage,
            global_index,
            keep_u: Vec::new(),
            keep_v: Vec::new(),
            bias: Vec::new(),
            bias_narrow: Vec::new(),
            narrow_bias_ok: false,
            uniform: None,
            vth: Vec::new(),
            refract: Vec::new(),
            noise_enabled: Vec::new(),
            any_noise: false,
            has_bias: false,
            axon_row0: Vec::new(),
            axon_n_atoms: Vec::new(),
            axon_base: Vec::new(),
            entry_row0: Vec::new(),
            row_start: Vec::new(),
            row_shift: Vec::new(),
            row_input_bound: Vec::new(),
            max_row_input_bound: 0,
            syn_target: Vec::new(),
            syn_weight: Vec::new(),
            syn_weight_compact: Vec::new(),
            syn_delay: Vec::new(),
            out_start: Vec::new(),
            out_targets: Vec::new(),
            u: Vec::new(),
            v: Vec::new(),
            refractory: Vec::new(),
            ring: Vec::new(),
            ring_len: 1,
            acc_narrow: Vec::new(),
            narrow_shift: 0,
            uniform_row_shift: None,
            prng: CorePrng::for_core(master_seed, global_index),
            noise_buf: Vec::new(),
            spike_flags: Vec::new(),
            spiked: Vec::new(),
            inbox_now: Vec::new(),
            inbox_next: Vec::new(),
            currents_now: Vec::new(),
            currents_next: Vec::new(),
            counters: StepCounters::default(),
            first_overflow: None,
            at_rest: true,
            awake_list: AwakeList::default(),
            n_biased: 0,
            compartments_visited: 0,
            next_step_hint: 1,
            learning: None,
            learning_delay_limit: max_synaptic_delay.min(u8::MAX as u32) as u8,
            learning_error: None,
            reward_routes: Vec::new(),
        };
        rt.derive_tables()?;
        if let Some(l) = &rt.learning {
            l.prepare_initial_weights(&mut rt.syn_weight);
        }
        Ok(rt)
    }

    pub fn n_compartments(&self) -> usize {
        self.u.len()
    }

    pub fn address(&self) -> CoreAddress {
        self.image.address
    }

    /// Rebuilds every derived table from the image and grows the state to match it, keeping the
    /// existing dynamic state (and in-flight delayed input) as it is. Learning engines whose
    /// synapse layout is unchanged keep their traces and clocks; others start afresh.
    pub fn derive_tables(&mut self) -> Result<(), ChipError> {
        let cx = &self.image.compartments;
        let n = cx.len();
        self.keep_u = cx.decay_u.iter().map(|&d| keep_u(d) as i32).collect();
        self.keep_v = cx.decay_v.iter().map(|&d| keep_v(d) as i32).collect();
        self.bias =
            cx.bias_mant.iter().zip(&cx.bias_exp).map(|(&m, &e)| (m as i64).wrapping_shl(e as u32)).collect();
        self.narrow_bias_ok = self.bias.iter().all(|b| b.unsigned_abs() < NARROW_BIAS_LIMIT as u64);
        self.bias_narrow =
            if self.narrow_bias_ok { self.bias.iter().map(|&b| b as i32).collect() } else { Vec::new() };
        self.vth = cx.vth_mant.iter().map(|&m| ((m as i64) << VTH_EXP) as i32).collect();
        self.refract = cx.refract_delay.clone();
        self.noise_enabled = cx.noise_enabled.clone();
        self.uniform =
            match (self.keep_u.first(), self.keep_v.first(), self.vth.first(), self.refract.first()) {
                (Some(&keep_u), Some(&keep_v), Some(&vth), Some(&refract))
                    if self.keep_u.iter().all(|&x| x == keep_u)
                        && self.keep_v.iter().all(|&x| x == keep_v)
                        && self.vth.iter().all(|&x| x == vth)
                        && self.refract.iter().all(|&x| x == refract) =>
                {
                    Some(UniformParams { keep_u, keep_v, vth, refract })
                }
                _ => None,
            };
        self.any_noise = self.noise_enabled.iter().any(|&e| e);
        self.n_biased = self.bias.iter().filter(|&&b| b != 0).count();
        self.has_bias = self.n_biased > 0;
        self.awake_list.valid = false;

        self.entry_row0.clear();
        self.row_start.clear();
        self.row_shift.clear();
        self.row_input_bound.clear();
        self.syn_target.clear();
        self.syn_weight.clear();
        self.syn_delay.clear();
        let learning_delay = self.image.learning_profiles.iter().any(|p| {
            p.kind == crate::learning::ProfileKind::Loihi1
                && (p.program.dd.is_some() || p.program.reads(microcode::Variable::D))
        });
        let any_delay = self.usage.max_delay > 0 || learning_delay;
        for entry in &self.image.synapse_entries {
            self.entry_row0.push(self.row_start.len() as u32);
            let exp = self.image.synapse_groups.get(entry.group.index()).map_or(0, |g| g.weight_exp);
            let shift = (WEIGHT_EXP_OFFSET + exp as i32).max(0) as u8;
            for row in &entry.rows {
                self.row_start.push(self.syn_target.len() as u32);
                self.row_shift.push(shift);
                self.row_input_bound.push((row.len() as u64 * WEIGHT_MANT_ABS_MAX) << shift);
                self.syn_target.extend_from_slice(&row.targets);
                self.syn_weight.extend_from_slice(&row.weight_mant);
                if any_delay {
                    if row.delays.is_empty() {
                        self.syn_delay.extend(std::iter::repeat_n(0, row.len()));
                    } else {
                        self.syn_delay.extend_from_slice(&row.delays);
                    }
                }
            }
        }
        self.row_start.push(self.syn_target.len() as u32);
        self.max_row_input_bound = self.row_input_bound.iter().copied().max().unwrap_or(0);
        self.uniform_row_shift = match self.row_shift.first() {
            Some(&shift) if self.row_shift.iter().all(|&s| s == shift) => Some(shift),
            _ => None,
        };
        self.axon_row0 = self.image.input_axons.iter().map(|a| self.entry_row0[a.entry.index()]).collect();
        self.axon_n_atoms = self
            .image
            .input_axons
            .iter()
            .map(|a| self.image.synapse_entries[a.entry.index()].rows.len() as u16)
            .collect();
        self.axon_base = self.image.input_axons.iter().map(|a| a.compartment_base).collect();

        let previous = self.learning.take();
        let flat = FlatTables {
            image: &self.image,
            entry_row0: &self.entry_row0,
            row_start: &self.row_start,
            syn_target: &self.syn_target,
        };
        self.learning = CoreLearning::build(&flat, n, previous).map_err(|e| ChipError::InvalidImage {
            object: self.image.address.to_string(),
            message: format!("learning: {e}"),
        })?;
        let mut max_delay = self.usage.max_delay as usize;
        if self.learning.as_ref().is_some_and(|l| l.writes_synaptic_delay) {
            // A learning rule may move any plastic synapse up to the limit.
            max_delay = max_delay.max(self.learning_delay_limit as usize);
        }
        self.resize_state(n, max_delay + 1);
        self.refresh_compact_weights();
        Ok(())
    }

    /// Rebuilds the 8-bit delivery copy of the weights (after the tables or the weights changed
    /// other than through `set_weight_flat`).
    pub(crate) fn refresh_compact_weights(&mut self) {
        self.syn_weight_compact.clear();
        if self.learning.is_none() && self.syn_weight.iter().all(|&w| i8::try_from(w).is_ok()) {
            self.syn_weight_compact.extend(self.syn_weight.iter().map(|&w| w as i8));
        }
    }

    /// Writes the learned weights (and Loihi-1 delays) of plastic synapses back into the image,
    /// which is otherwise only the source of the tables.
    pub fn sync_learned_into_image(&mut self) {
        if self.learning.is_none() {
            return;
        }
        let delays = self.learning.as_ref().is_some_and(|l| l.writes_synaptic_delay);
        for (e, entry) in self.image.synapse_entries.iter_mut().enumerate() {
            if !self.image.synapse_groups.get(entry.group.index()).is_some_and(|g| g.plastic) {
                continue;
            }
            for (atom, row) in entry.rows.iter_mut().enumerate() {
                let r = self.entry_row0[e] as usize + atom;
                let (start, end) = (self.row_start[r] as usize, self.row_start[r + 1] as usize);
                row.weight_mant.copy_from_slice(&self.syn_weight[start..end]);
                if delays && !self.syn_delay.is_empty() {
                    row.delays = self.syn_delay[start..end].to_vec();
                }
            }
        }
    }

    /// The live weight mantissa of flat synapse `flat` (learning may have changed it).
    pub fn weight_flat(&self, flat: usize) -> i16 {
        self.syn_weight[flat]
    }

    /// The live delay of flat synapse `flat`.
    pub fn delay_flat(&self, flat: usize) -> u8 {
        self.syn_delay.get(flat).copied().unwrap_or(0)
    }

    fn resize_state(&mut self, n: usize, ring_len: usize) {
        let old_n = self.u.len();
        let old_len = self.ring_len;
        if n != old_n || ring_len != old_len || self.ring.len() != old_len * old_n {
            let mut ring = vec![0i64; ring_len * n];
            if old_n > 0 && self.ring.len() == old_len * old_n {
                // Slot s holds the input for every step t with t % len == s; re-home each pending
                // value for the next `old_len` steps at its new slot.
                let next = self.next_step_hint;
                for d in 0..old_len as u64 {
                    let step = next + d;
                    let from = (step % old_len as u64) as usize * old_n;
                    let to = (step % ring_len as u64) as usize * n;
                    if d as usize >= ring_len {
                        break;
                    }
                    ring[to..to + old_n].copy_from_slice(&self.ring[from..from + old_n]);
                }
            }
            self.ring = ring;
            self.ring_len = ring_len;
        }
        self.u.resize(n, 0);
        self.v.resize(n, 0);
        self.refractory.resize(n, 0);
        self.noise_buf.resize(n, 0);
        self.spike_flags.resize(n, 0);
        self.awake_list.flag.resize(n, 0);
        if self.acc_narrow.len() != n + TARGET_WINDOW {
            // Zeroed allocation: the padding's pages are never touched, so never backed by memory.
            self.acc_narrow = vec![0; n + TARGET_WINDOW];
        }
        self.awake_list.valid = false;
    }

    pub fn axon_count(&self) -> usize {
        self.axon_base.len()
    }

    pub fn atoms_of(&self, axon: usize) -> Option<u16> {
        self.axon_n_atoms.get(axon).copied()
    }

    /// Flat synapse index of `(entry, atom, k)`.
    pub fn synapse_index(&self, entry: usize, atom: usize, k: usize) -> Option<usize> {
        let row = *self.entry_row0.get(entry)? as usize + atom;
        let rows_in_entry = self.image.synapse_entries.get(entry)?.rows.len();
        if atom >= rows_in_entry {
            return None;
        }
        let start = self.row_start[row] as usize;
        let end = self.row_start[row + 1] as usize;
        (start + k < end).then_some(start + k)
    }

    pub fn set_weight_flat(&mut self, flat: usize, weight_mant: i16) {
        self.syn_weight[flat] = weight_mant;
        if !self.syn_weight_compact.is_empty() {
            match i8::try_from(weight_mant) {
                Ok(w) => self.syn_weight_compact[flat] = w,
                Err(_) => self.syn_weight_compact.clear(),
            }
        }
    }

    /// Clears the dynamic state: u, v, refractory counters, accumulators and in-flight spikes.
    pub fn reset_state(&mut self) {
        self.u.fill(0);
        self.v.fill(0);
        self.refractory.fill(0);
        self.ring.fill(0);
        let n = self.u.len();
        self.acc_narrow[..n].fill(0);
        self.inbox_now.clear();
        self.inbox_next.clear();
        self.currents_now.clear();
        self.currents_next.clear();
        self.spiked.clear();
        self.at_rest = true;
        self.awake_list.valid = false;
    }

    /// Feeds an FNV-1a hash with the dynamic state.
    pub fn hash_state(&self, h: &mut u64) {
        let mut feed = |x: u64| {
            for b in x.to_le_bytes() {
                *h ^= b as u64;
                *h = h.wrapping_mul(0x0000_0100_0000_01B3);
            }
        };
        feed(self.global_index);
        if self.learning.is_some() {
            // Learning changes the tables: the weights and delays are state too.
            for &w in &self.syn_weight {
                feed(w as u16 as u64);
            }
            for &d in &self.syn_delay {
                feed(d as u64);
            }
        }
        for i in 0..self.u.len() {
            feed(self.u[i] as u32 as u64 | ((self.v[i] as u32 as u64) << 32));
            feed(self.refractory[i] as u64);
        }
        for &q in &self.ring {
            feed(q as u64);
        }
        for s in &self.inbox_next {
            feed(s.axon.0 as u64 | ((s.atom as u64) << 32));
        }
        feed(self.prng.clone().next_u64());
    }

    /// One step of this core: integrate the inbox into the accumulators, then update every
    /// compartment. `step` is the step being computed (1-based); `recorded_draws`, if given,
    /// replaces the PRNG's noise draws for this step (one per compartment).
    pub fn step(&mut self, step: u64, recorded_draws: Option<&[i32]>, strict: bool, skip_idle: bool) {
        self.next_step_hint = step + 1;
        self.counters = StepCounters::default();
        self.first_overflow = None;
        self.spiked.clear();
        self.learning_error = None;
        if let Some(l) = self.learning.as_deref_mut() {
            std::mem::swap(&mut l.reward_now, &mut l.reward_next);
            l.reward_next.clear();
        }
        let n = self.u.len();
        if skip_idle
            && self.learning.is_none()
            && self.at_rest
            && self.ring_len == 1
            && self.inbox_now.is_empty()
            && self.currents_now.is_empty()
            && !self.has_bias
            && !self.any_noise
        {
            // u = v = 0 with no input, bias or noise stays 0 and cannot spike (vth >= 0).
            self.compartments_visited = 0;
            return;
        }
        let slot = (step % self.ring_len as u64) as usize;
        let narrow = self.narrow_input_fits();
        // The awake list needs every input to land in the slot read now (no delays) and no noise
        // (a noise draw wakes every compartment, and the draws must be taken in compartment order).
        let list_possible = skip_idle && self.ring_len == 1 && !self.any_noise;
        let use_list = list_possible && self.awake_list.valid;
        match (narrow, use_list) {
            (true, true) => self.integrate_narrow::<true>(),
            (true, false) => self.integrate_narrow::<false>(),
            (false, true) => self.integrate::<true>(step, slot),
            (false, false) => self.integrate::<false>(step, slot),
        }

        // Learning, part 1: the pre spikes of the rows that were delivered this step.
        if let Some(learning) = self.learning.as_deref_mut() {
            let prng = &mut self.prng;
            let mut rng = crate::learning::StochasticRounding(|| prng.next_u64());
            for &InputSpike { axon, atom } in &self.inbox_now {
                let a = axon.index();
                if self.axon_base[a] < 0 {
                    continue;
                }
                let row = self.axon_row0[a] as usize + atom as usize;
                if let Some((p, pre)) = learning.pre_of_row(row) {
                    if let Err(e) = learning.tables[p].engine.record_pre_spike(pre, &mut rng) {
                        self.learning_error.get_or_insert(e.to_string());
                    }
                }
            }
        }

        let noise = self.any_noise;
        if noise {
            let exp = self.image.noise.exp as i32;
            let off = self.image.noise.mant_offset;
            for i in 0..n {
                self.noise_buf[i] = if self.noise_enabled[i] {
                    let draw = match recorded_draws {
                        Some(d) => d[i],
                        None => self.prng.next_noise_draw(),
                    };
                    noise_value(draw, exp, off)
                } else {
                    0
                };
            }
        }
        let at_membrane = self.image.noise.at_membrane;
        if use_list && self.awake_list.list.len() * AWAKE_LIST_MAX_FRACTION_INV <= n {
            if strict {
                self.update_awake::<true>(narrow);
            } else {
                self.update_awake::<false>(narrow);
            }
        } else {
            let kernel = narrow && !noise && !strict && self.narrow_bias_ok;
            if narrow && !kernel {
                // The general loop reads the 64-bit accumulators (slot 0: no delays).
                let shift = self.narrow_shift;
                for (q, a) in self.ring[..n].iter_mut().zip(&mut self.acc_narrow[..n]) {
                    *q += (*a as i64) << shift;
                    *a = 0;
                }
            }
            let awake_after = match (noise, at_membrane, strict) {
                _ if kernel => self.update_narrow(),
                (false, _, false) => self.update::<0, false>(slot),
                (false, _, true) => self.update::<0, true>(slot),
                (true, false, false) => self.update::<1, false>(slot),
                (true, false, true) => self.update::<1, true>(slot),
                (true, true, false) => self.update::<2, false>(slot),
                (true, true, true) => self.update::<2, true>(slot),
            };
            collect_spikes(&self.spike_flags, &mut self.spiked);
            self.awake_list.valid = false;
            if list_possible && (awake_after + self.n_biased) * AWAKE_LIST_REBUILD_FRACTION_INV <= n {
                self.rebuild_awake();
            }
        }
        self.counters.spikes = self.spiked.len() as u64;
        if self.learning.is_some() {
            self.learn();
        }
    }

    /// Learning, part 2 (after the compartment update): post spikes, reward spikes, then the end
    /// of the step for every engine. The updated weights and delays are delivered from the next
    /// step on.
    fn learn(&mut self) {
        let Some(learning) = self.learning.as_deref_mut() else { return };
        let prng = &mut self.prng;
        let mut next_u64 = || prng.next_u64();
        let mut error = None;
        {
            let mut rng = crate::learning::StochasticRounding(&mut next_u64);
            let rewards = std::mem::take(&mut learning.reward_now);
            for t in &mut learning.tables {
                for &c in &self.spiked {
                    if let Err(e) = t.engine.record_post_spike(c, &mut rng) {
                        error.get_or_insert(e.to_string());
                    }
                }
                for &ch in &rewards {
                    if let Err(e) = t.engine.record_reward_spike(ch, &mut rng) {
                        error.get_or_insert(e.to_string());
                    }
                }
            }
            learning.reward_now = rewards;
            learning.reward_now.clear();
        }
        match learning.end_step(&mut self.syn_weight, &mut self.syn_delay, self.learning_delay_limit, prng) {
            Ok(n) => self.counters.learning_updates = n,
            Err(e) => {
                error.get_or_insert(e.to_string());
            }
        }
        if let Some(e) = error {
            self.learning_error.get_or_insert(e);
        }
    }

    /// Where the row an input spike delivers lies in the flat tables; `None` for an unused axon.
    #[inline(always)]
    fn row_span(&self, spike: InputSpike) -> Option<RowSpan> {
        let a = spike.axon.index();
        let base = usize::try_from(self.axon_base[a]).ok()?;
        let row = self.axon_row0[a] as usize + spike.atom as usize;
        Some(RowSpan {
            row,
            base,
            start: self.row_start[row] as usize,
            end: self.row_start[row + 1] as usize,
            shift: self.row_shift[row] as u32,
        })
    }

    /// Adds this step's input to the accumulators. `MARK`: also put every compartment that receives
    /// input on the awake list (only used without delays).
    fn integrate<const MARK: bool>(&mut self, step: u64, slot: usize) {
        let n = self.u.len();
        let mut events = 0u64;
        let delays = !self.syn_delay.is_empty();
        let ring_len = self.ring_len as u64;
        for k in 0..self.inbox_now.len() {
            let Some(RowSpan { base, start, end, shift, .. }) = self.row_span(self.inbox_now[k]) else {
                continue;
            };
            events += (end - start) as u64;
            let targets = &self.syn_target[start..end];
            let weights = &self.syn_weight[start..end];
            if !delays {
                let acc = &mut self.ring[slot * n + base..slot * n + n];
                for (&t, &w) in targets.iter().zip(weights) {
                    acc[t as usize] += (w as i64) << shift;
                }
            } else {
                let ds = &self.syn_delay[start..end];
                for ((&t, &w), &d) in targets.iter().zip(weights).zip(ds) {
                    let s = ((step + d as u64) % ring_len) as usize;
                    self.ring[s * n + base + t as usize] += (w as i64) << shift;
                }
            }
            if MARK {
                self.awake_list.mark_row(base, targets);
            }
        }
        for &(cx, current) in &self.currents_now {
            self.ring[slot * n + cx as usize] += current as i64;
            if MARK {
                self.awake_list.mark(cx as usize);
            }
        }
        self.counters.synaptic_events = events;
        self.counters.axon_spikes = self.inbox_now.len() as u64;
    }

    /// Whether this step's input can accumulate in 32 bits: no delays (everything lands in the
    /// slot read now) and a bound on any one compartment's input below `NARROW_ACCUMULATOR_LIMIT`.
    /// The bound adds every delivered row's worst case, so it holds for whatever the weights are.
    fn narrow_input_fits(&self) -> bool {
        if self.ring_len != 1 {
            return false;
        }
        let currents =
            self.currents_now.iter().fold(0u64, |sum, &(_, c)| sum.saturating_add(c.unsigned_abs() as u64));
        let quick = (self.inbox_now.len() as u64).saturating_mul(self.max_row_input_bound);
        if quick.saturating_add(currents) < NARROW_ACCUMULATOR_LIMIT {
            return true;
        }
        let mut bound = currents;
        for &spike in &self.inbox_now {
            if let Some(span) = self.row_span(spike) {
                bound += self.row_input_bound[span.row];
                if bound >= NARROW_ACCUMULATOR_LIMIT {
                    return false;
                }
            }
        }
        bound < NARROW_ACCUMULATOR_LIMIT
    }

    /// `integrate` for a narrow step: the same sums, in the 32-bit accumulators.
    fn integrate_narrow<const MARK: bool>(&mut self) {
        let mut events = 0u64;
        let common_shift = self.uniform_row_shift.filter(|_| self.currents_now.is_empty());
        self.narrow_shift = common_shift.unwrap_or(0) as u32;
        let compact = !self.syn_weight_compact.is_empty();
        for k in 0..self.inbox_now.len() {
            // The rows of spiking axons are scattered through the synapse table, where the
            // hardware prefetchers cannot follow: ask for a later row while this one is added.
            if let Some(ahead) = self.inbox_now.get(k + PREFETCH_ROWS_AHEAD).and_then(|&s| self.row_span(s)) {
                prefetch(&self.syn_target[ahead.start..ahead.end]);
                if compact {
                    prefetch(&self.syn_weight_compact[ahead.start..ahead.end]);
                } else {
                    prefetch(&self.syn_weight[ahead.start..ahead.end]);
                }
            }
            let Some(RowSpan { base, start, end, shift, .. }) = self.row_span(self.inbox_now[k]) else {
                continue;
            };
            events += (end - start) as u64;
            let targets = &self.syn_target[start..end];
            // `base` <= n, so the window always exists.
            if let Some(acc) = self.acc_narrow[base..].first_chunk_mut::<TARGET_WINDOW>() {
                let shifted = common_shift.is_none();
                if compact {
                    deliver_row_narrow(acc, targets, &self.syn_weight_compact[start..end], shifted, shift);
                } else {
                    deliver_row_narrow(acc, targets, &self.syn_weight[start..end], shifted, shift);
                }
            }
            if MARK {
                self.awake_list.mark_row(base, targets);
            }
        }
        for &(cx, current) in &self.currents_now {
            let q = &mut self.acc_narrow[cx as usize];
            *q = q.wrapping_add(current);
            if MARK {
                self.awake_list.mark(cx as usize);
            }
        }
        self.counters.synaptic_events = events;
        self.counters.axon_spikes = self.inbox_now.len() as u64;
    }

    /// The compartment update for a narrow step without noise, strict mode or a bias beyond
    /// `NARROW_BIAS_LIMIT`: `lif_update` in 32-bit lanes, so that the loop vectorises. Every
    /// intermediate is exact in 32 bits under those conditions (see `decay_narrow`), so it gives
    /// the same state, spikes and overflow counts. Returns what `update` returns.
    fn update_narrow(&mut self) -> usize {
        let n = self.u.len();
        let state = NarrowState {
            acc: &mut self.acc_narrow[..n],
            u: &mut self.u[..n],
            v: &mut self.v[..n],
            refractory: &mut self.refractory[..n],
            flags: &mut self.spike_flags[..n],
        };
        let params = NarrowParams {
            q_shift: self.narrow_shift,
            keep_u: &self.keep_u[..n],
            keep_v: &self.keep_v[..n],
            bias: &self.bias_narrow[..n],
            vth: &self.vth[..n],
            refract: &self.refract[..n],
            vmin: self.image.vmin,
            vmax: self.image.vmax,
        };
        let out = match (self.uniform, self.has_bias) {
            (Some(uniform), false) => narrow_kernel::<true, false>(state, &params, uniform),
            (Some(uniform), true) => narrow_kernel::<true, true>(state, &params, uniform),
            (None, has_bias) => {
                let any = UniformParams { keep_u: 0, keep_v: 0, vth: 0, refract: 0 };
                if has_bias {
                    narrow_kernel::<false, true>(state, &params, any)
                } else {
                    narrow_kernel::<false, false>(state, &params, any)
                }
            }
        };
        self.counters.overflow_q = out.overflow_q;
        self.counters.overflow_u = out.overflow_u;
        self.counters.overflow_u2 = out.overflow_u2;
        self.first_overflow = None;
        self.at_rest = out.awake == 0;
        self.compartments_visited = n as u64;
        out.awake
    }

    /// The compartment update of FORMAT.md step 5 over every compartment. `NOISE`: 0 none, 1 at
    /// the dendrite (into q), 2 at the membrane (into u2). Returns how many compartments are left
    /// with a non-zero u, v or refractory count (the awake list's size, bias aside).
    fn update<const NOISE: u8, const STRICT: bool>(&mut self, slot: usize) -> usize {
        let n = self.u.len();
        let (vmin, vmax) = (self.image.vmin, self.image.vmax);
        let q_all = &mut self.ring[slot * n..slot * n + n];
        let u = &mut self.u[..n];
        let v = &mut self.v[..n];
        let refractory = &mut self.refractory[..n];
        let flags = &mut self.spike_flags[..n];
        let keep_u = &self.keep_u[..n];
        let keep_v = &self.keep_v[..n];
        let bias = &self.bias[..n];
        let vth = &self.vth[..n];
        let refract = &self.refract[..n];
        let noise = &self.noise_buf[..n];
        let mut overflows = OverflowTally::default();
        let mut busy = 0i32;
        let mut awake = 0usize;
        for i in 0..n {
            let mut q = q_all[i];
            q_all[i] = 0;
            let (mut noise_q, mut noise_u2) = (0, 0);
            if NOISE == 1 {
                noise_q = noise[i];
            }
            if NOISE == 2 {
                noise_u2 = noise[i];
            }
            q += noise_q;
            let params = CompartmentParams {
                keep_u: keep_u[i] as i64,
                keep_v: keep_v[i] as i64,
                bias: bias[i],
                vth: vth[i],
                refract: refract[i],
                vmin,
                vmax,
            };
            let out = lif_update::<STRICT>(q, noise_u2, &mut u[i], &mut v[i], &mut refractory[i], &params);
            overflows.count::<STRICT>(i, out.overflow);
            flags[i] = out.spike as u8;
            busy |= out.state_or;
            awake += (out.state_or != 0) as usize;
        }
        overflows.store(&mut self.counters, &mut self.first_overflow);
        self.at_rest = busy == 0;
        self.compartments_visited = n as u64;
        awake
    }

    /// The same update, visiting only the awake list (no noise, no delays: see `awake`). The list
    /// is sorted first, so spikes and the first overflow come out in compartment order exactly as
    /// the full loop gives them; compartments that fall asleep leave the list.
    fn update_awake<const STRICT: bool>(&mut self, narrow: bool) {
        if !self.awake_list.sorted {
            self.awake_list.list.sort_unstable();
            self.awake_list.sorted = true;
        }
        let (vmin, vmax) = (self.image.vmin, self.image.vmax);
        let mut overflows = OverflowTally::default();
        let mut busy = 0i32;
        let mut kept = 0usize;
        for k in 0..self.awake_list.list.len() {
            let i = self.awake_list.list[k] as usize;
            let q = if narrow {
                (std::mem::take(&mut self.acc_narrow[i]) as i64) << self.narrow_shift
            } else {
                std::mem::take(&mut self.ring[i])
            };
            let params = CompartmentParams {
                keep_u: self.keep_u[i] as i64,
                keep_v: self.keep_v[i] as i64,
                bias: self.bias[i],
                vth: self.vth[i],
                refract: self.refract[i],
                vmin,
                vmax,
            };
            let out =
                lif_update::<STRICT>(q, 0, &mut self.u[i], &mut self.v[i], &mut self.refractory[i], &params);
            overflows.count::<STRICT>(i, out.overflow);
            if out.spike {
                self.spiked.push(CompartmentIdx(i as u32));
            }
            busy |= out.state_or;
            if out.state_or != 0 || params.bias != 0 {
                self.awake_list.list[kept] = i as u32;
                kept += 1;
            } else {
                self.awake_list.flag[i] = 0;
            }
        }
        self.compartments_visited = self.awake_list.list.len() as u64;
        self.awake_list.list.truncate(kept);
        overflows.store(&mut self.counters, &mut self.first_overflow);
        self.at_rest = busy == 0;
    }

    /// Rebuilds the awake list from the state after a full update.
    fn rebuild_awake(&mut self) {
        self.awake_list.list.clear();
        for i in 0..self.u.len() {
            let awake = (self.u[i] | self.v[i] | self.refractory[i] as i32) != 0 || self.bias[i] != 0;
            self.awake_list.flag[i] = awake as u8;
            if awake {
                self.awake_list.list.push(i as u32);
            }
        }
        self.awake_list.sorted = true;
        self.awake_list.valid = true;
    }

    /// The first overflow of the last step as an error (strict mode).
    pub fn overflow_error(&self, step: u64) -> Option<ChipError> {
        self.first_overflow.map(|(compartment, kind)| ChipError::Overflow {
            step,
            core: self.address(),
            compartment,
            kind,
        })
    }
}

/// The per-compartment idle skip's list of awake compartments (see `CoreRuntime::awake_list`).
#[derive(Debug, Default)]
struct AwakeList {
    /// The compartments, in the order they woke up unless `sorted`.
    list: Vec<u32>,
    /// `flag[i]` says whether compartment i is in `list`.
    flag: Vec<u8>,
    sorted: bool,
    /// Whether the list describes the current state (derived state: see `CoreRuntime`).
    valid: bool,
}

impl AwakeList {
    /// Puts compartment `cx` on the list if it is not there yet.
    #[inline(always)]
    fn mark(&mut self, cx: usize) {
        if self.flag[cx] == 0 {
            self.flag[cx] = 1;
            self.list.push(cx as u32);
            self.sorted = false;
        }
    }

    /// Marks every target of one delivered row.
    fn mark_row(&mut self, base: usize, targets: &[u16]) {
        for &t in targets {
            self.mark(base + t as usize);
        }
    }
}

/// Where one delivered row lies in a core's flat tables.
#[derive(Debug, Clone, Copy)]
struct RowSpan {
    row: usize,
    /// The axon's compartment base (targets are relative to it).
    base: usize,
    start: usize,
    end: usize,
    shift: u32,
}

/// One compartment's decoded parameters for [`lif_update`].
struct CompartmentParams {
    keep_u: i64,
    keep_v: i64,
    bias: i64,
    vth: i32,
    refract: u8,
    vmin: i32,
    vmax: i32,
}

/// What one compartment's update produced.
struct LifOutcome {
    spike: bool,
    /// Which of q, u, u2 wrapped (bits 0, 1, 2).
    overflow: u8,
    /// u | v | refractory after the update: 0 exactly when the compartment is at rest.
    state_or: i32,
}

const OVERFLOW_BIT_Q: u8 = 1;
const OVERFLOW_BIT_U: u8 = 2;
const OVERFLOW_BIT_U2: u8 = 4;

/// FORMAT.md step 5 for one compartment: q (input plus dendritic noise) into u, bias and membrane
/// noise into u2, then v, the refractory counter and the threshold test. Shared by the full loop
/// and the awake list so that the two cannot drift apart.
#[inline(always)]
fn lif_update<const STRICT: bool>(
    q: i64,
    noise_u2: i64,
    u: &mut i32,
    v: &mut i32,
    refractory: &mut u8,
    p: &CompartmentParams,
) -> LifOutcome {
    let qw = wrap_q(q);
    let u_raw = decay(*u as i64, p.keep_u) + qw;
    let uw = wrap_u(u_raw);
    let u2_raw = uw + p.bias + noise_u2;
    let u2 = wrap_u(u2_raw);
    let overflow = (((qw != q) as u8) * OVERFLOW_BIT_Q)
        | (((uw != u_raw) as u8) * OVERFLOW_BIT_U)
        | (((u2 != u2_raw) as u8) * OVERFLOW_BIT_U2);
    // v is 32-bit signed arithmetic without a 23-bit wrap (nengo-loihi's int32), then clamped.
    let mut vi = (decay(*v as i64, p.keep_v) as i32).wrapping_add(u2 as i32);
    vi = vi.clamp(p.vmin, p.vmax);
    let r = *refractory;
    if r > 0 {
        vi = 0;
    }
    let spike = vi > p.vth;
    if spike {
        vi = 0;
    }
    let r_new = if spike { p.refract } else { r }.saturating_sub(1);
    *refractory = r_new;
    *u = uw as i32;
    *v = vi;
    LifOutcome { spike, overflow, state_or: uw as i32 | vi | r_new as i32 }
}

/// Overflow counts of one update, and (strict mode) the first compartment that overflowed.
#[derive(Default)]
struct OverflowTally {
    q: u64,
    u: u64,
    u2: u64,
    first: Option<(CompartmentIdx, OverflowKind)>,
}

impl OverflowTally {
    #[inline(always)]
    fn count<const STRICT: bool>(&mut self, compartment: usize, overflow: u8) {
        self.q += (overflow & OVERFLOW_BIT_Q != 0) as u64;
        self.u += (overflow & OVERFLOW_BIT_U != 0) as u64;
        self.u2 += (overflow & OVERFLOW_BIT_U2 != 0) as u64;
        if STRICT && overflow != 0 && self.first.is_none() {
            let kind = if overflow & OVERFLOW_BIT_Q != 0 {
                OverflowKind::Q
            } else if overflow & OVERFLOW_BIT_U != 0 {
                OverflowKind::U
            } else {
                OverflowKind::U2
            };
            self.first = Some((CompartmentIdx(compartment as u32), kind));
        }
    }

    fn store(self, counters: &mut StepCounters, first_overflow: &mut Option<(CompartmentIdx, OverflowKind)>) {
        counters.overflow_q = self.q;
        counters.overflow_u = self.u;
        counters.overflow_u2 = self.u2;
        *first_overflow = self.first;
    }
}

/// The dynamic state the narrow kernel updates (all of length n).
struct NarrowState<'a> {
    acc: &'a mut [i32],
    u: &'a mut [i32],
    v: &'a mut [i32],
    refractory: &'a mut [u8],
    flags: &'a mut [u8],
}

/// The decoded compartment parameters the narrow kernel reads.
struct NarrowParams<'a> {
    /// The accumulators hold q >> this.
    q_shift: u32,
    keep_u: &'a [i32],
    keep_v: &'a [i32],
    bias: &'a [i32],
    vth: &'a [i32],
    refract: &'a [u8],
    vmin: i32,
    vmax: i32,
}

/// The parameters every compartment of a core shares, when they do (the usual case: Loihi cores
/// hold a handful of compartment profiles, and a block is usually one). Bias may still vary.
#[derive(Debug, Clone, Copy, PartialEq)]
struct UniformParams {
    keep_u: i32,
    keep_v: i32,
    vth: i32,
    refract: u8,
}

struct NarrowOutcome {
    overflow_q: u64,
    overflow_u: u64,
    overflow_u2: u64,
    awake: usize,
}

/// `lif_update` for every compartment in 32-bit arithmetic. `UNIFORM`: the parameters come from
/// `uniform` rather than the per-compartment slices; `BIAS`: add the bias (else it is all 0).
/// Under the narrow conditions (|q| < 2^31, |bias| < 2^29) every intermediate is exact, so the
/// state, spikes and overflow counts are those of `lif_update`. It is kept lean in live values
/// (no separate at-rest flag) so that the loop stays in registers and vectorises.
#[inline(never)]
fn narrow_kernel<const UNIFORM: bool, const BIAS: bool>(
    state: NarrowState<'_>,
    params: &NarrowParams<'_>,
    uniform: UniformParams,
) -> NarrowOutcome {
    let NarrowState { acc, u, v, refractory, flags } = state;
    let n = acc.len();
    let (u, v, refractory, flags) = (&mut u[..n], &mut v[..n], &mut refractory[..n], &mut flags[..n]);
    let (keep_u, keep_v, bias, vth, refract) = if UNIFORM {
        (&[][..], &[][..], if BIAS { &params.bias[..n] } else { &[][..] }, &[][..], &[][..])
    } else {
        (
            &params.keep_u[..n],
            &params.keep_v[..n],
            if BIAS { &params.bias[..n] } else { &[][..] },
            &params.vth[..n],
            &params.refract[..n],
        )
    };
    let (vmin, vmax, q_shift) = (params.vmin, params.vmax, params.q_shift);
    // 32-bit counters (a core has at most 2^16 compartments) keep four lanes per vector.
    let (mut overflow_q, mut overflow_u, mut overflow_u2) = (0u32, 0u32, 0u32);
    let mut awake = 0u32;
    for i in 0..n {
        let (ku, kv, th, rd) = if UNIFORM {
            (uniform.keep_u, uniform.keep_v, uniform.vth, uniform.refract)
        } else {
            (keep_u[i], keep_v[i], vth[i], refract[i])
        };
        let q = acc[i] << q_shift;
        acc[i] = 0;
        let qw = wrap_narrow(q, Q_BITS);
        let u_raw = decay_narrow(u[i], ku).wrapping_add(qw);
        let uw = wrap_narrow(u_raw, U_BITS);
        let (u2_raw, u2) = if BIAS {
            let raw = uw.wrapping_add(bias[i]);
            (raw, wrap_narrow(raw, U_BITS))
        } else {
            (uw, uw)
        };
        overflow_q += (qw != q) as u32;
        overflow_u += (uw != u_raw) as u32;
        overflow_u2 += (u2 != u2_raw) as u32;
        let r = refractory[i];
        // max/min rather than clamp: clamp asserts vmin <= vmax on every call.
        let vi = decay_narrow(v[i], kv).wrapping_add(u2).max(vmin).min(vmax);
        let vi = if r > 0 { 0 } else { vi };
        let spike = vi > th;
        let vi = if spike { 0 } else { vi };
        let r_new = if spike { rd } else { r }.saturating_sub(1);
        refractory[i] = r_new;
        u[i] = uw;
        v[i] = vi;
        flags[i] = spike as u8;
        awake += ((uw | vi | r_new as i32) != 0) as u32;
    }
    NarrowOutcome {
        overflow_q: overflow_q as u64,
        overflow_u: overflow_u as u64,
        overflow_u2: overflow_u2 as u64,
        awake: awake as usize,
    }
}

/// How many input spikes ahead `integrate_narrow` prefetches synapse rows.
const PREFETCH_ROWS_AHEAD: usize = 4;
/// The prefetch granularity.
const CACHE_LINE_BYTES: usize = 64;

/// A hint to bring `data` into the cache; it changes no result.
#[inline(always)]
#[allow(unsafe_code)]
fn prefetch<T>(data: &[T]) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        let first = data.as_ptr() as *const i8;
        for offset in (0..std::mem::size_of_val(data)).step_by(CACHE_LINE_BYTES) {
            // SAFETY: `first + offset` lies inside `data`, and a prefetch never faults and never
            // changes memory or program state; it is the one unsafe call of the crate.
            unsafe { _mm_prefetch::<_MM_HINT_T0>(first.add(offset)) };
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = data;
}

/// Synapse targets are u16 offsets from the axon's compartment base, so a window of 2^16
/// accumulators from the base holds every target: indexing a fixed-size window by a u16 needs no
/// bounds check. The accumulators are padded to `n + TARGET_WINDOW`; targets are checked against
/// the core size when the image is, so the padding is never written.
const TARGET_WINDOW: usize = 1 << 16;

/// Adds one row to a block's 32-bit accumulators. A separate function so that the loop keeps its
/// pointers in registers (the caller's awake-list bookkeeping would spill them).
/// `shifted`: add `w << shift`; otherwise plain mantissas (the core's common shift is applied
/// once per compartment by the update). Two loops, so that neither tests the flag per event.
#[inline(never)]
fn deliver_row_narrow<W: Copy + Into<i32>>(
    acc: &mut [i32; TARGET_WINDOW],
    targets: &[u16],
    weights: &[W],
    shifted: bool,
    shift: u32,
) {
    if shifted {
        for (&t, &w) in targets.iter().zip(weights) {
            acc[t as usize] = acc[t as usize].wrapping_add(w.into() << shift);
        }
    } else {
        for (&t, &w) in targets.iter().zip(weights) {
            acc[t as usize] = acc[t as usize].wrapping_add(w.into());
        }
    }
}

/// `wrap(x, bits)` in 32 bits (`bits` < 31).
#[inline(always)]
fn wrap_narrow(x: i32, bits: u32) -> i32 {
    let shift = 31 - bits;
    x.wrapping_shl(shift).wrapping_shr(shift)
}

/// `decay(x, keep)` in 32-bit lanes for every i32 `x` and `keep` in `0..=4096`: with
/// |x| = hi * 4096 + lo, floor(|x| * keep / 4096) = hi * keep + floor(lo * keep / 4096), and each
/// term (hi < 2^20, lo < 2^12) and the result (at most |x| <= 2^31) fit in u32.
#[inline(always)]
fn decay_narrow(x: i32, keep: i32) -> i32 {
    let magnitude = x.unsigned_abs();
    let keep = keep as u32;
    let r = (magnitude >> DECAY_BITS) * keep + (((magnitude & DECAY_MASK) * keep) >> DECAY_BITS);
    // Negate without a branch: sign is all ones for negative x.
    let sign = x >> 31;
    ((r as i32) ^ sign).wrapping_sub(sign)
}

const DECAY_MASK: u32 = (1 << DECAY_BITS) - 1;

/// Appends the index of every set flag, in order, reading eight flags at a time (most are 0).
fn collect_spikes(flags: &[u8], out: &mut Vec<CompartmentIdx>) {
    // A local vector keeps its length and pointer in registers across the pushes.
    let mut spiked = std::mem::take(out);
    spiked.reserve(flags.len());
    let mut chunks = flags.chunks_exact(8);
    let mut base = 0u32;
    for chunk in &mut chunks {
        let mut word = u64::from_le_bytes(chunk.try_into().unwrap_or([0; 8]));
        while word != 0 {
            let bit = word.trailing_zeros();
            spiked.push(CompartmentIdx(base + bit / 8));
            word &= !(0xFFu64 << (bit / 8 * 8));
        }
        base += 8;
    }
    for (k, &f) in chunks.remainder().iter().enumerate() {
        if f != 0 {
            spiked.push(CompartmentIdx(base + k as u32));
        }
    }
    *out = spiked;
}
