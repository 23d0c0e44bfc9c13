//! The hardware-near IR between a network and a chip image: blocks of compartments with their
//! input synapse groups and output axon groups, as nengo-loihi's `LoihiBlock`. A block is what one
//! core holds under `core-per-block`; `pack` puts several on one core.
//!
//! Two stages share the shapes: [`FloatBlock`] (float32 parameters, before discretization) and
//! [`Block`] (the chip's integers).

use serde::{Deserialize, Serialize};

/// Index of a block in the compiled model's block list.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct BlockIdx(pub usize);

/// Index of an input (a spike source that occupies no core) in the compiled model's input list.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct InputIdx(pub usize);

/// One weight entry of a synapse group: an `n_atoms x n_targets` matrix of weights and the local
/// target compartment of each weight, row-major.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WeightEntry<W> {
    pub n_atoms: usize,
    pub n_targets: usize,
    pub weights: Vec<W>,
    pub indices: Vec<u32>,
}

impl<W: Copy> WeightEntry<W> {
    /// A single-atom entry (the usual case: one row of a dense or sparse matrix).
    pub fn row(weights: Vec<W>, indices: Vec<u32>) -> Self {
        debug_assert_eq!(weights.len(), indices.len());
        WeightEntry { n_atoms: 1, n_targets: weights.len(), weights, indices }
    }
    pub fn len(&self) -> usize {
        self.weights.len()
    }
    pub fn is_empty(&self) -> bool {
        self.weights.is_empty()
    }
    pub fn atom_weights(&self, atom: usize) -> &[W] {
        &self.weights[atom * self.n_targets..(atom + 1) * self.n_targets]
    }
    pub fn atom_indices(&self, atom: usize) -> &[u32] {
        &self.indices[atom * self.n_targets..(atom + 1) * self.n_targets]
    }
}

/// How spikes address a synapse group: one axon per source (discrete) or shared weights with
/// compartment bases (population axons, 16 or 32 bits per spike).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum PopType {
    Discrete,
    Pop16,
    Pop32,
}

impl PopType {
    pub fn code(self) -> u8 {
        match self {
            PopType::Discrete => 0,
            PopType::Pop16 => 16,
            PopType::Pop32 => 32,
        }
    }
    pub fn from_code(code: i64) -> Option<PopType> {
        match code {
            0 => Some(PopType::Discrete),
            16 => Some(PopType::Pop16),
            32 => Some(PopType::Pop32),
            _ => None,
        }
    }
    /// Output-axon table slots one axon of this type takes at its source.
    pub fn slots_per_axon(self) -> usize {
        if self == PopType::Pop32 {
            2
        } else {
            1
        }
    }
}

/// A synapse group's memory format (nengo-loihi's `SynapseConfig`). The stored fields are the
/// encoded ones; the `real_*` methods decode them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct SynapseFormat {
    /// Weight exponent: an integer weight is `weight_mant << (6 + weight_exp)`.
    pub weight_exp: i32,
    /// Encoded weight width, an index into [`WEIGHT_BITS_MAP`].
    pub weight_bits: u8,
    /// 1 = mixed-sign weights (one bit of the mantissa is the sign).
    pub fanout_type: u8,
    /// 0 = sparse with explicit indices, 3 = dense (no index bits).
    pub compression: u8,
    /// Encoded index width, an index into [`INDEX_BITS_MAP`].
    pub idx_bits: u8,
    /// Weights per synapse-memory chunk, minus one.
    pub n_synapses: u16,
    pub delay_bits: u8,
    pub tag_bits: u8,
}

/// Decoded weight widths for each `weight_bits` code.
pub const WEIGHT_BITS_MAP: [u32; 8] = [0, 1, 2, 3, 4, 5, 6, 8];
/// Decoded index widths for each `idx_bits` code.
pub const INDEX_BITS_MAP: [u32; 8] = [0, 6, 7, 8, 9, 10, 11, 12];
/// The weight width code nengo-loihi uses for every synapse (8 real bits).
pub const DEFAULT_WEIGHT_BITS: u8 = 7;
/// Dense compression: no index bits.
pub const COMPRESSION_DENSE: u8 = 3;
/// Sparse compression: each weight carries its index.
pub const COMPRESSION_SPARSE: u8 = 0;
/// Weights per chunk minus one, as nengo-loihi sets it.
pub const DEFAULT_N_SYNAPSES: u16 = 63;
/// Weight exponents are relative to this fixed shift (`2^6` = one weight unit).
pub const WEIGHT_EXP_BASE: i32 = 6;

impl SynapseFormat {
    pub fn real_weight_bits(&self) -> u32 {
        WEIGHT_BITS_MAP[usize::from(self.weight_bits.min(7))]
    }
    pub fn real_idx_bits(&self) -> u32 {
        INDEX_BITS_MAP[usize::from(self.idx_bits.min(7))]
    }
    pub fn is_mixed(&self) -> bool {
        self.fanout_type == 1
    }
    /// Bits the weight mantissa is shifted right by when stored.
    pub fn shift_bits(&self) -> i32 {
        8 - self.real_weight_bits() as i32 + i32::from(self.is_mixed())
    }
    pub fn real_weight_exp(&self) -> i32 {
        WEIGHT_EXP_BASE + self.weight_exp
    }
    /// Synapse-memory bits one weight entry of `n_weights` weights takes (nengo-loihi's
    /// `bits_per_axon`): chunks of `n_synapses + 1` weights, each with a header, rounded up to
    /// whole memory words.
    pub fn entry_bits(&self, n_weights: usize, memory: &SynapseMemoryLayout) -> u64 {
        let mut bits_per_weight =
            u64::from(self.real_weight_bits()) + u64::from(self.delay_bits) + u64::from(self.tag_bits);
        if self.compression == COMPRESSION_SPARSE {
            bits_per_weight += u64::from(self.real_idx_bits());
        }
        let chunk_len = usize::from(self.n_synapses) + 1;
        let word = memory.word_bits;
        let mut bits = 0_u64;
        let mut start = 0;
        while start < n_weights {
            let n = (n_weights - start).min(chunk_len) as u64;
            let chunk = n * bits_per_weight + memory.chunk_header_bits;
            bits += chunk.div_ceil(word) * word;
            start += chunk_len;
        }
        bits
    }
}

/// The smallest `idx_bits` code whose decoded width holds `max_index`, or `None` when even 12 bits
/// are too few (the block has to be split).
pub fn idx_bits_for(max_index: Option<u32>) -> Option<u8> {
    let needed = match max_index {
        None => 0,
        Some(m) => (u64::from(m) + 1).next_power_of_two().trailing_zeros(),
    };
    INDEX_BITS_MAP.iter().position(|&v| v >= needed).map(|i| i as u8)
}

/// Synapse-memory chunking constants (per core type).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct SynapseMemoryLayout {
    pub chunk_header_bits: u64,
    pub word_bits: u64,
}

impl Default for SynapseMemoryLayout {
    fn default() -> Self {
        // nengo-loihi: 4 bits of synapse format index + 6 bits of synapse count; 64-bit words.
        SynapseMemoryLayout { chunk_header_bits: 10, word_bits: 64 }
    }
}

/// A synapse group: the weights a block receives through `n_axons` input axons.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SynapseGroup<W, L> {
    pub label: String,
    pub n_axons: usize,
    pub entries: Vec<WeightEntry<W>>,
    /// `None`: axon `a` uses entry `a`.
    pub axon_to_weight_map: Option<Vec<usize>>,
    /// `None`: base 0. A negative base marks an unused axon.
    pub axon_compartment_bases: Option<Vec<i32>>,
    pub pop_type: PopType,
    pub format: SynapseFormat,
    pub learning: Option<L>,
    /// Synaptic delay of every synapse of the group, in steps.
    pub delay: u8,
}

impl<W, L> SynapseGroup<W, L> {
    /// Synapse-memory bits of the whole group.
    pub fn bits(&self, memory: &SynapseMemoryLayout) -> u64 {
        self.entries.iter().map(|e| self.format.entry_bits(e.weights.len(), memory)).sum()
    }
    /// Largest local target index over all entries (bases not included, as nengo-loihi counts).
    pub fn max_index(&self) -> Option<u32> {
        self.entries.iter().flat_map(|e| e.indices.iter().copied()).max()
    }
    pub fn weight_entry_of_axon(&self, axon: usize) -> usize {
        match &self.axon_to_weight_map {
            Some(m) => m[axon],
            None => axon,
        }
    }
    pub fn n_weights(&self) -> usize {
        self.entries.iter().map(|e| e.weights.len()).sum()
    }
}

/// Learning inputs of a float synapse, before discretization.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum FloatLearning {
    /// nengo-loihi's PES: `learning_rate` already includes the learn-epoch factor, `tracing_tau`
    /// is in steps, `tracing_mag` in float trace units.
    Pes { learning_rate: f64, tracing_tau: f64, tracing_mag: f64, wgt_exp: i32 },
    /// A learning-engine rule (microcode text) with an optional reinforcement channel; the weight
    /// exponent is chosen as for a static synapse.
    Rule { rule: String, reinforcement: Option<String> },
}

/// Discretized learning parameters of a synapse.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Learning {
    Pes(PesParams),
    Rule { rule: String, reinforcement: Option<String> },
}

/// nengo-loihi's PES parameters as the chip uses them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PesParams {
    pub train_epoch: u32,
    pub learn_epoch: u32,
    pub tracing_tau: i64,
    /// Trace increment, an exact multiple of 1/128.
    pub tracing_mag: f64,
    pub trace_decay: f64,
    pub lr_int: i64,
    pub lr_exp: i64,
    pub real_weight_exp: i32,
    pub learn_frac: u32,
    pub overflow_bits: i32,
    pub learning_index: usize,
    pub n_errors: usize,
}

pub type FloatSynapse = SynapseGroup<f32, FloatLearning>;
pub type Synapse = SynapseGroup<i32, Learning>;

/// Where an axon group's spikes go.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct SynapseTarget {
    pub block: BlockIdx,
    pub synapse: usize,
}

/// An output axon group of a block or an input.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Axon {
    pub label: String,
    pub target: SynapseTarget,
    pub n_axons: usize,
    /// `None`: source `i` drives axon `i`; `-1` = no axon.
    pub compartment_map: Option<Vec<i32>>,
    /// `None`: atom 0.
    pub compartment_atoms: Option<Vec<u32>>,
    pub slots_per_axon: usize,
}

impl Axon {
    /// Output-axon table slots this group takes at its source.
    pub fn slots(&self) -> usize {
        self.slots_per_axon * self.n_axons
    }
    /// The target axon of source `i`, if any.
    pub fn axon_of(&self, source: usize) -> Option<usize> {
        match &self.compartment_map {
            None => Some(source),
            Some(m) => usize::try_from(m[source]).ok(),
        }
    }
    pub fn atom_of(&self, source: usize) -> u32 {
        self.compartment_atoms.as_ref().map_or(0, |a| a[source])
    }
}

/// Compartment parameters before discretization (float32 where nengo-loihi keeps float32).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FloatCompartments {
    pub decay_u: Vec<f32>,
    pub decay_v: Vec<f32>,
    pub vth: Vec<f32>,
    pub bias: Vec<f32>,
    pub refract_delay: Vec<i32>,
    pub enable_noise: Vec<bool>,
    pub scale_u: bool,
    pub scale_v: bool,
    pub vmin: f64,
    /// `f64::INFINITY` for no upper clamp.
    pub vmax: f64,
    /// Base-10 exponent of the noise amplitude in voltage units.
    pub noise_exp: f64,
    pub noise_offset: f64,
    pub noise_at_membrane: u8,
}

impl FloatCompartments {
    pub fn len(&self) -> usize {
        self.decay_u.len()
    }
    pub fn is_empty(&self) -> bool {
        self.decay_u.is_empty()
    }
}

/// Compartment parameters as the chip holds them.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Compartments {
    pub decay_u: Vec<i32>,
    pub decay_v: Vec<i32>,
    /// Threshold mantissa; the threshold is `vth_mant << 6`.
    pub vth_mant: Vec<i32>,
    pub bias_mant: Vec<i32>,
    pub bias_exp: Vec<i32>,
    pub refract_delay: Vec<i32>,
    pub enable_noise: Vec<bool>,
    /// Lower voltage clamp, `-(2^vmin_exp) + 1`.
    pub vmin: i32,
    /// Upper voltage clamp, `2^(9 + 2 vmax_exp) - 1`.
    pub vmax: i32,
    pub noise_exp: i32,
    pub noise_mant_offset: i32,
    pub noise_at_membrane: u8,
}

/// The threshold's fixed exponent: `vth = vth_mant << VTH_EXP`.
pub const VTH_EXP: u32 = 6;

impl Compartments {
    pub fn len(&self) -> usize {
        self.decay_u.len()
    }
    pub fn is_empty(&self) -> bool {
        self.decay_u.is_empty()
    }
    pub fn vth(&self, i: usize) -> i64 {
        i64::from(self.vth_mant[i]) << VTH_EXP
    }
    pub fn bias(&self, i: usize) -> i64 {
        i64::from(self.bias_mant[i]) << self.bias_exp[i]
    }
}

/// A block before discretization.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FloatBlock {
    pub label: String,
    pub compartments: FloatCompartments,
    pub synapses: Vec<FloatSynapse>,
    pub axons: Vec<Axon>,
    /// The largest filter time constant among the block's inputs (`None`: no filter).
    pub tau_s: Option<f64>,
}

/// A discretized block.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Block {
    pub label: String,
    pub compartments: Compartments,
    pub synapses: Vec<Synapse>,
    pub axons: Vec<Axon>,
}

impl Block {
    pub fn n_compartments(&self) -> usize {
        self.compartments.len()
    }
}
