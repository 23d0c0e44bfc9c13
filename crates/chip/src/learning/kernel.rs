//! The batched fixed-point kernel: a profile's rules compiled once per engine into products whose
//! factors are split into those that only depend on the row (the synapse's pre neuron and the
//! epoch) and those gathered per synapse (the post neuron's traces and spike bit, `w`, `d`, `t`,
//! and a pre trace read at the post spike's time).
//!
//! The engine walks its candidate synapses in ascending order, as before; the kernel evaluates
//! the row-invariant part of every product once per row (whenever the pre neuron changes) and per
//! synapse only multiplies in the gathered factors, then shifts, clips, accumulates and rounds
//! exactly as the general interpreter ([`super::evaluate::product_fixed`] per product, the
//! saturating accumulator, the engine's stochastic rounding). Every product is an exact integer
//! (at most 4 factors of at most 10 bits and a 4-bit mantissa), so computing it in another
//! order gives the same bits, and the draws are taken at the same sites in the same order.
//!
//! The kernel covers every program under fixed-point evaluation with per-neuron traces (the
//! `loihi1` and `lava_bitapprox` profiles); f64 evaluation and per-synapse traces stay on the
//! general interpreter. A test compares the two over random rules, traces and weights.

use microcode::{Dependency, FactorKind, Program, RuleTarget, Variable};

use super::evaluate::{ACCUMULATOR_BITS, ACCUMULATOR_FRACTION_BITS, ACCUMULATOR_MAX, ACCUMULATOR_MIN};
use super::profile::{
    Evaluation, LearningProfile, Rounding, SignMode, Strategies, TraceGranularity, TraceKind,
};
use super::random::{Carry, RandomSite};

/// Where one factor's raw value (before its offset) comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
enum Source {
    /// A disabled trace: always 0.
    Zero,
    /// The profile's reward channel: its r0 bit and its r1 (the same for every synapse).
    RewardSpike,
    RewardTrace,
    /// The row's pre neuron: its x0 bit.
    PreSpike,
    /// The pre neuron's trace at history offset `offset` (slot * history length) and the
    /// product's time: row-invariant for x0 and uK products, gathered for y0 products.
    PreTrace {
        offset: usize,
    },
    /// The post compartment's y0 bit.
    PostSpike,
    /// The post compartment's trace at history offset `offset` and the product's time.
    PostTrace {
        offset: usize,
    },
    Weight,
    Delay,
    Tag,
}

/// One factor: `clip(raw + offset, lo, hi)`, or its sign.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
struct KernelFactor {
    source: Source,
    offset: i64,
    lo: i64,
    hi: i64,
    sign: bool,
}

impl KernelFactor {
    #[inline(always)]
    fn value(&self, raw: i64) -> i64 {
        let v = (raw + self.offset).clamp(self.lo, self.hi);
        if self.sign {
            v.signum()
        } else {
            v
        }
    }
}

/// When a product's dependency fires and at which history time its factors are read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
enum When {
    /// x0: the row's pre spike, read at its time.
    PreSpike,
    /// y0: the synapse's post spike, read at its time.
    PostSpike,
    /// uK: the epoch counter is a multiple of 2^K, read at the epoch's end.
    Epoch(usize),
}

#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
struct KernelProduct {
    when: When,
    mantissa: i64,
    overflow_shift: u32,
    /// `exponent + 7`: a left shift (capped at 40) when >= 0, else a right shift (capped at 63).
    exponent_shift: i32,
    /// Evaluated once per row into the row's partial product (with the mantissa).
    hoisted: Vec<KernelFactor>,
    /// Multiplied in per synapse.
    gathered: Vec<KernelFactor>,
}

impl KernelProduct {
    /// Overflow shift, exponent shift and the accumulator clip of a finished product.
    #[inline(always)]
    fn finish(&self, mac: i64) -> i64 {
        let mac = mac >> self.overflow_shift;
        let left = self.exponent_shift;
        let mac = if left >= 0 { mac << left.min(40) } else { mac >> (-left).min(63) };
        mac.clamp(ACCUMULATOR_MIN, ACCUMULATOR_MAX)
    }
}

#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
struct KernelRule {
    target: RuleTarget,
    products: Vec<KernelProduct>,
    rounding: RuleRounding,
}

/// How a rule's accumulator becomes the variable's new value.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
struct RuleRounding {
    target: RuleTarget,
    /// The sign-mode saturation of the accumulator before rounding.
    acc_lo: i64,
    acc_hi: i64,
    /// log2 of the rounding grid in accumulator units (grid bits + 7), and of the grid (a
    /// power of two, so the rounded count is shifted back onto it).
    unit_bits: u32,
    grid_bits: u32,
    /// The variable's clip range.
    lo: i64,
    hi: i64,
}

/// A profile's rules compiled for the kernel, in [`RuleTarget::ALL`] order.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub(super) struct Kernel {
    rules: Vec<KernelRule>,
    n_products: usize,
    /// The trace history length (`t_epoch + 1`) the factor offsets were computed for.
    history_len: usize,
    /// The fused shape, when the program has it: one rule whose products each gather at most one
    /// factor, a trace or the post spike bit. Each product then becomes a per-row table.
    tabled: Option<Vec<TabledProduct>>,
}

/// How a product of the fused shape is looked up per synapse.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
enum TabledProduct {
    /// Its value depends on the synapse only through the post spike time (a pre trace read
    /// then, the y0 bit, or only the y0 gate): a table over `ty`, gate included.
    ByPostTime,
    /// Its value is a function of one post trace value (read at the row's time, or at the post
    /// spike's time when `post_gated`): a table over the 8-bit value.
    ByPostValue { offset: usize, post_gated: bool },
}

/// The trace histories and spike times of one learning phase, as the kernel reads them.
pub(super) struct KernelBanks<'a> {
    /// `[(owner * traces + slot) * history_len + h]`.
    pub pre_history: &'a [u8],
    pub pre_stride: usize,
    /// Within-epoch time of each pre neuron's last spike (0 = none).
    pub pre_last_spike: &'a [u8],
    pub post_history: &'a [u8],
    pub post_stride: usize,
    pub post_last_spike: &'a [u8],
    pub post_compartment: &'a [crate::ids::CompartmentIdx],
    pub t_epoch: usize,
    pub time_dependencies: [bool; 10],
    pub reward_spiked: bool,
    pub reward_trace: i64,
}

/// The row-invariant part of every product for the row being evaluated.
pub(super) struct RowState {
    pre: usize,
    tx: usize,
    /// Per product (all rules, in order): mantissa times the hoisted factors; for a product
    /// without gathered factors, its finished value.
    partial: Vec<i64>,
    /// Per product: the dependency fired for the row (x0, uK; y0 products are checked per synapse).
    active: Vec<bool>,
    /// Per batch entry: the post compartment's history base and spike time, each rule's
    /// accumulator, one product's partial value (reused from batch to batch).
    post_base: Vec<usize>,
    ty: Vec<usize>,
    accs: Vec<i64>,
    mac: Vec<i64>,
    /// Fused shape: per product, its value by post spike time (`[p * history_len + ty]`) or by
    /// post trace value (`[p * 256 + v]`); the value tables are built once a row is long enough.
    time_tables: Vec<i64>,
    value_tables: Vec<i64>,
    value_tables_ready: bool,
}

/// Entries of a by-value table: every 8-bit trace value.
const VALUE_TABLE_LEN: usize = 1 << u8::BITS;
/// A row builds its by-value tables once it has this many candidates in one batch; shorter rows
/// compute the products directly.
const VALUE_TABLE_MIN_BATCH: usize = 64;

/// Products the fused loop holds; a row with more active products takes the general batch.
const MAX_TABLED_PRODUCTS: usize = 8;

/// Synapses per batch: enough to amortise the per-product setup, small enough for the stack.
pub(super) const KERNEL_BATCH: usize = 128;

/// Candidate synapses of one pre neuron, ascending, evaluated together.
pub(super) struct Batch {
    pub pre: usize,
    pub len: usize,
    pub synapse: [u32; KERNEL_BATCH],
}

impl Batch {
    pub(super) fn new() -> Self {
        Batch { pre: 0, len: 0, synapse: [0; KERNEL_BATCH] }
    }
}

impl Kernel {
    /// The kernel for `profile` under `strategies`, or `None` where the general interpreter runs
    /// (f64 evaluation, per-synapse traces).
    pub(super) fn compile(profile: &LearningProfile, strategies: &Strategies) -> Option<Kernel> {
        let Evaluation::FixedPoint { mantissa_bits_in_shift } = strategies.evaluation else { return None };
        if strategies.granularity != TraceGranularity::PerNeuron {
            return None;
        }
        let history_len = usize::from(profile.t_epoch) + 1;
        let program: &Program = &profile.program;
        // The slots of the engine's trace banks: enabled traces in bank order.
        let slot = |kinds: &[TraceKind], kind: TraceKind| -> Option<usize> {
            kinds.iter().filter(|k| profile.traces.get(**k).is_some()).position(|k| *k == kind)
        };
        let mut n_products = 0;
        let rules: Vec<KernelRule> = RuleTarget::ALL
            .into_iter()
            .filter_map(|target| program.rule(target).map(|rule| (target, rule)))
            .map(|(target, rule)| {
                let products: Vec<KernelProduct> = rule
                    .products
                    .iter()
                    .map(|p| {
                        let when = match p.dependency {
                            Dependency::X0 => When::PreSpike,
                            Dependency::Y0 => When::PostSpike,
                            Dependency::U(k) => When::Epoch(usize::from(k)),
                        };
                        let (mut hoisted, mut gathered) = (Vec::new(), Vec::new());
                        for f in &p.factors {
                            let trace = |kinds: &[TraceKind], kind, pre: bool| match slot(kinds, kind) {
                                None => Source::Zero,
                                Some(k) if pre => Source::PreTrace { offset: k * history_len },
                                Some(k) => Source::PostTrace { offset: k * history_len },
                            };
                            let source = match f.variable {
                                Variable::X0 => Source::PreSpike,
                                Variable::Y0 => Source::PostSpike,
                                Variable::X1 => trace(&TraceKind::PRE, TraceKind::X1, true),
                                Variable::X2 => trace(&TraceKind::PRE, TraceKind::X2, true),
                                Variable::Y1 => trace(&TraceKind::POST, TraceKind::Y1, false),
                                Variable::Y2 => trace(&TraceKind::POST, TraceKind::Y2, false),
                                Variable::Y3 => trace(&TraceKind::POST, TraceKind::Y3, false),
                                Variable::R0 => Source::RewardSpike,
                                Variable::R1 => Source::RewardTrace,
                                Variable::W => Source::Weight,
                                Variable::D => Source::Delay,
                                Variable::T => Source::Tag,
                            };
                            let width = f.variable.width_bits();
                            let factor = KernelFactor {
                                source,
                                offset: i64::from(f.offset),
                                sign: f.kind == FactorKind::Sign,
                                lo: -(1i64 << width),
                                hi: (1i64 << width) - 1,
                            };
                            let row_invariant = match source {
                                Source::Zero
                                | Source::RewardSpike
                                | Source::RewardTrace
                                | Source::PreSpike => true,
                                // Read at the pre spike or the epoch's end: the row's time.
                                Source::PreTrace { .. } => when != When::PostSpike,
                                _ => false,
                            };
                            if row_invariant {
                                hoisted.push(factor);
                            } else {
                                gathered.push(factor);
                            }
                        }
                        n_products += 1;
                        KernelProduct {
                            when,
                            mantissa: i64::from(p.mantissa),
                            overflow_shift: (p.factor_width_bits() + mantissa_bits_in_shift)
                                .saturating_sub(ACCUMULATOR_BITS),
                            exponent_shift: i32::from(p.exponent) + ACCUMULATOR_FRACTION_BITS as i32,
                            hoisted,
                            gathered,
                        }
                    })
                    .collect();
                let (acc_lo, acc_hi) = match (target, profile.weight.sign_mode) {
                    (RuleTarget::Dw, SignMode::Excitatory) | (RuleTarget::Dd, _) => (0, i64::MAX),
                    (RuleTarget::Dw, SignMode::Inhibitory) => (i64::MIN, 0),
                    _ => (i64::MIN, i64::MAX),
                };
                let grid = match (strategies.rounding, target) {
                    (Rounding::WeightGridStochastic, RuleTarget::Dw) => i64::from(profile.weight.precision()),
                    _ => 1,
                };
                let (lo, hi) = match target {
                    RuleTarget::Dw => profile.weight_bounds(),
                    RuleTarget::Dd => strategies.delay_range,
                    RuleTarget::Dt => strategies.tag_range,
                };
                KernelRule {
                    target,
                    products,
                    rounding: RuleRounding {
                        target,
                        acc_lo,
                        acc_hi,
                        unit_bits: grid.trailing_zeros() + ACCUMULATOR_FRACTION_BITS,
                        grid_bits: grid.trailing_zeros(),
                        lo: i64::from(lo),
                        hi: i64::from(hi),
                    },
                }
            })
            .collect();
        let tabled = Self::tabled_shape(&rules);
        Some(Kernel { rules, n_products, history_len, tabled })
    }

    fn tabled_shape(rules: &[KernelRule]) -> Option<Vec<TabledProduct>> {
        let [rule] = rules else { return None };
        rule.products
            .iter()
            .map(|p| {
                let post_gated = p.when == When::PostSpike;
                match p.gathered.as_slice() {
                    [] => Some(TabledProduct::ByPostTime),
                    [f] => match f.source {
                        Source::PostSpike => Some(TabledProduct::ByPostTime),
                        Source::PreTrace { .. } if post_gated => Some(TabledProduct::ByPostTime),
                        Source::PostTrace { offset } => {
                            Some(TabledProduct::ByPostValue { offset, post_gated })
                        }
                        _ => None,
                    },
                    _ => None,
                }
            })
            .collect()
    }

    /// Whether the program has the fused (per-row table) shape.
    #[cfg(test)]
    pub(super) fn is_tabled(&self) -> bool {
        self.tabled.is_some()
    }

    /// A row state that matches no row yet.
    pub(super) fn row_state(&self) -> RowState {
        RowState {
            pre: usize::MAX,
            tx: 0,
            partial: vec![0; self.n_products],
            active: vec![false; self.n_products],
            post_base: vec![0; KERNEL_BATCH],
            ty: vec![0; KERNEL_BATCH],
            accs: vec![0; KERNEL_BATCH * self.rules.len()],
            mac: vec![0; KERNEL_BATCH],
            time_tables: vec![0; self.n_products * self.history_len],
            value_tables: vec![0; self.n_products * VALUE_TABLE_LEN],
            value_tables_ready: false,
        }
    }

    /// Evaluates the row-invariant part of every product for pre neuron `pre`.
    fn load_row(&self, row: &mut RowState, pre: usize, banks: &KernelBanks<'_>) {
        row.pre = pre;
        row.tx = usize::from(banks.pre_last_spike[pre]);
        let pre_base = pre * banks.pre_stride;
        let mut i = 0;
        for rule in &self.rules {
            for p in &rule.products {
                let (active, h) = match p.when {
                    When::PreSpike => (row.tx > 0, row.tx),
                    When::Epoch(k) => (banks.time_dependencies[k], banks.t_epoch),
                    // Its pre traces are gathered at the post spike's time.
                    When::PostSpike => (true, 0),
                };
                let mut mac = p.mantissa;
                for f in &p.hoisted {
                    let raw = match f.source {
                        Source::RewardSpike => i64::from(banks.reward_spiked),
                        Source::RewardTrace => banks.reward_trace,
                        Source::PreSpike => i64::from(row.tx > 0),
                        Source::PreTrace { offset } => i64::from(banks.pre_history[pre_base + offset + h]),
                        _ => 0,
                    };
                    mac = mac.wrapping_mul(f.value(raw));
                }
                row.active[i] = active;
                row.partial[i] = if p.gathered.is_empty() { p.finish(mac) } else { mac };
                i += 1;
            }
        }
        row.value_tables_ready = false;
        if let (Some(tabled), [rule]) = (&self.tabled, self.rules.as_slice()) {
            let len = self.history_len;
            for (i, (t, p)) in tabled.iter().zip(&rule.products).enumerate() {
                if *t != TabledProduct::ByPostTime || !row.active[i] {
                    continue;
                }
                let table = &mut row.time_tables[i * len..(i + 1) * len];
                let post_gated = p.when == When::PostSpike;
                for (ty, entry) in table.iter_mut().enumerate() {
                    *entry = match p.gathered.first() {
                        _ if post_gated && ty == 0 => 0,
                        None => row.partial[i],
                        Some(f) => {
                            let raw = match f.source {
                                Source::PostSpike => i64::from(ty > 0),
                                Source::PreTrace { offset } => {
                                    i64::from(banks.pre_history[pre_base + offset + ty])
                                }
                                _ => 0,
                            };
                            p.finish(row.partial[i].wrapping_mul(f.value(raw)))
                        }
                    };
                }
            }
        }
    }

    fn build_value_tables(&self, row: &mut RowState) {
        let (Some(tabled), [rule]) = (&self.tabled, self.rules.as_slice()) else { return };
        for (i, (t, p)) in tabled.iter().zip(&rule.products).enumerate() {
            if !matches!(t, TabledProduct::ByPostValue { .. }) || !row.active[i] {
                continue;
            }
            let Some(f) = p.gathered.first() else { continue };
            let table = &mut row.value_tables[i * VALUE_TABLE_LEN..(i + 1) * VALUE_TABLE_LEN];
            for (raw, entry) in table.iter_mut().enumerate() {
                *entry = p.finish(row.partial[i].wrapping_mul(f.value(raw as i64)));
            }
        }
        row.value_tables_ready = true;
    }

    /// [`Kernel::run_batch`] for the fused shape: per synapse, each active product is one table
    /// lookup (or, in a short row, one multiply), then the rounding.
    fn run_tabled_batch(
        &self,
        tabled: &[TabledProduct],
        batch: &Batch,
        row: &mut RowState,
        banks: &KernelBanks<'_>,
        synapses: &mut super::engine::PlasticSynapses<'_>,
        carry: &mut impl Carry,
    ) {
        let [rule] = self.rules.as_slice() else { return };
        let n = batch.len;
        if n >= VALUE_TABLE_MIN_BATCH && !row.value_tables_ready {
            self.build_value_tables(row);
        }
        let len = self.history_len;
        /// One active product of the row, ready for lookups.
        #[derive(Clone, Copy)]
        enum Lookup {
            Time {
                base: usize,
            },
            /// `time`: the row's read time (pre spike or epoch end) unless `post_gated`.
            Value {
                base: usize,
                offset: usize,
                post_gated: bool,
                time: usize,
            },
            Direct {
                product: usize,
                offset: usize,
                post_gated: bool,
                time: usize,
            },
        }
        let mut lookups = [Lookup::Time { base: 0 }; MAX_TABLED_PRODUCTS];
        let mut k = 0;
        for (i, t) in tabled.iter().enumerate() {
            if !row.active[i] {
                continue;
            }
            if k == MAX_TABLED_PRODUCTS {
                // More products than the fused loop holds: the general batch runs instead.
                return self.run_general_batch(batch, row, banks, synapses, carry);
            }
            let time = if rule.products[i].when == When::PreSpike { row.tx } else { banks.t_epoch };
            lookups[k] = match *t {
                TabledProduct::ByPostTime => Lookup::Time { base: i * len },
                TabledProduct::ByPostValue { offset, post_gated } if row.value_tables_ready => {
                    Lookup::Value { base: i * VALUE_TABLE_LEN, offset, post_gated, time }
                }
                TabledProduct::ByPostValue { offset, post_gated } => {
                    Lookup::Direct { product: i, offset, post_gated, time }
                }
            };
            k += 1;
        }
        let lookups = &lookups[..k];
        let rounding = rule.rounding;
        let variable = match rule.target {
            RuleTarget::Dw => Source::Weight,
            RuleTarget::Dd => Source::Delay,
            RuleTarget::Dt => Source::Tag,
        };
        // The interpreter clips after every addition, an inactive product's 0 included. A
        // product skipped here (inactive for the row) is such a clip; only a skipped first
        // product can change anything (after any addition the accumulator is in range), and
        // it clips the variable itself.
        let clip_up_front = !row.active.first().copied().unwrap_or(true);
        let js = &batch.synapse[..n];
        let RowState { post_base, ty, accs, time_tables, value_tables, partial, .. } = row;
        let (post_base, ty, acc) = (&mut post_base[..n], &mut ty[..n], &mut accs[..n]);
        for (((&s, base), t), a) in js.iter().zip(post_base.iter_mut()).zip(ty.iter_mut()).zip(acc.iter_mut())
        {
            let s = s as usize;
            let post = banks.post_compartment[s].index();
            *base = post * banks.post_stride;
            *t = usize::from(banks.post_last_spike[post]);
            let value = match variable {
                Source::Weight => i64::from(synapses.weight_mant[s]),
                Source::Delay => synapses.delay.get(s).map_or(0, |&d| i64::from(d)),
                _ => synapses.tag.get(s).map_or(0, |&t| i64::from(t)),
            } << ACCUMULATOR_FRACTION_BITS;
            *a = if clip_up_front { value.clamp(ACCUMULATOR_MIN, ACCUMULATOR_MAX) } else { value };
        }
        let add = |a: &mut i64, value: i64| *a = (*a + value).clamp(ACCUMULATOR_MIN, ACCUMULATOR_MAX);
        let history = banks.post_history;
        for lookup in lookups {
            match *lookup {
                Lookup::Time { base } => {
                    let table = &time_tables[base..base + len];
                    for (a, &t) in acc.iter_mut().zip(ty.iter()) {
                        add(a, table[t]);
                    }
                }
                Lookup::Value { base, offset, post_gated: false, time } => {
                    let table = &value_tables[base..base + VALUE_TABLE_LEN];
                    for (a, &b) in acc.iter_mut().zip(post_base.iter()) {
                        add(a, table[usize::from(history[b + offset + time])]);
                    }
                }
                Lookup::Value { base, offset, post_gated: true, .. } => {
                    let table = &value_tables[base..base + VALUE_TABLE_LEN];
                    for ((a, &b), &t) in acc.iter_mut().zip(post_base.iter()).zip(ty.iter()) {
                        let v = table[usize::from(history[b + offset + t])];
                        add(a, if t > 0 { v } else { 0 });
                    }
                }
                Lookup::Direct { product, offset, post_gated, time } => {
                    let p = &rule.products[product];
                    let Some(f) = p.gathered.first() else { continue };
                    let partial = partial[product];
                    for ((a, &b), &t) in acc.iter_mut().zip(post_base.iter()).zip(ty.iter()) {
                        let h = if post_gated { t } else { time };
                        let v = p.finish(partial.wrapping_mul(f.value(i64::from(history[b + offset + h]))));
                        add(a, if post_gated && t == 0 { 0 } else { v });
                    }
                }
            }
        }
        carry.localised(|carry| {
            if rounding.target == RuleTarget::Dw {
                // The common target, its write hoisted out of the loop.
                let weight = &mut *synapses.weight_mant;
                for (&s, &a) in js.iter().zip(acc.iter()) {
                    weight[s as usize] = round(&rounding, a, s as usize, carry) as i16;
                }
            } else {
                for (&s, &a) in js.iter().zip(acc.iter()) {
                    round_and_write(&rounding, a, s as usize, synapses, carry);
                }
            }
        });
    }

    /// Runs every rule on the synapses of `batch` (ascending, one pre neuron) and writes the
    /// results: the general interpreter's `evaluate_synapse` for fixed-point profiles, bit for
    /// bit and draw for draw. Products are evaluated product by product over the batch; the
    /// roundings then run synapse by synapse (`dw`, `dd`, `dt` of one synapse before the next
    /// synapse), the order the interpreter draws in.
    pub(super) fn run_batch(
        &self,
        batch: &Batch,
        row: &mut RowState,
        banks: &KernelBanks<'_>,
        synapses: &mut super::engine::PlasticSynapses<'_>,
        carry: &mut impl Carry,
    ) {
        if batch.pre != row.pre {
            self.load_row(row, batch.pre, banks);
        }
        match &self.tabled {
            Some(tabled) => self.run_tabled_batch(tabled, batch, row, banks, synapses, carry),
            None => self.run_general_batch(batch, row, banks, synapses, carry),
        }
    }

    /// Any program: product by product over the batch, then the roundings.
    fn run_general_batch(
        &self,
        batch: &Batch,
        row: &mut RowState,
        banks: &KernelBanks<'_>,
        synapses: &mut super::engine::PlasticSynapses<'_>,
        carry: &mut impl Carry,
    ) {
        let n = batch.len;
        let js = &batch.synapse[..n];
        let tx = row.tx;
        let pre_base = batch.pre * banks.pre_stride;
        let RowState { post_base, ty, accs, mac, active: row_active, partial: row_partial, .. } = row;
        let (post_base, ty) = (&mut post_base[..n], &mut ty[..n]);
        for ((&s, base), t) in js.iter().zip(post_base.iter_mut()).zip(ty.iter_mut()) {
            let post = banks.post_compartment[s as usize].index();
            *base = post * banks.post_stride;
            *t = usize::from(banks.post_last_spike[post]);
        }
        let (post_base, ty) = (&*post_base, &*ty);
        let weight = &*synapses.weight_mant;
        let delay = &*synapses.delay;
        let tag = &*synapses.tag;
        // The variables as they were before this epoch's writes (every read precedes the writes).
        let read = |source: Source, s: u32| -> i64 {
            let s = s as usize;
            match source {
                Source::Weight => i64::from(weight[s]),
                Source::Delay => delay.get(s).map_or(0, |&d| i64::from(d)),
                Source::Tag => tag.get(s).map_or(0, |&t| i64::from(t)),
                _ => 0,
            }
        };
        let mut i = 0;
        for (rule, acc) in self.rules.iter().zip(accs.chunks_exact_mut(KERNEL_BATCH)) {
            let acc = &mut acc[..n];
            let variable = match rule.target {
                RuleTarget::Dw => Source::Weight,
                RuleTarget::Dd => Source::Delay,
                RuleTarget::Dt => Source::Tag,
            };
            for (a, &s) in acc.iter_mut().zip(js) {
                *a = read(variable, s) << ACCUMULATOR_FRACTION_BITS;
            }
            // The interpreter clips after every addition, an inactive product's 0 included: a
            // skipped first product clips the variable itself; later ones find the accumulator
            // in range already.
            if !rule.products.is_empty() && !row_active[i] {
                acc.iter_mut().for_each(|a| *a = (*a).clamp(ACCUMULATOR_MIN, ACCUMULATOR_MAX));
            }
            for p in &rule.products {
                let (row_active, partial) = (row_active[i], row_partial[i]);
                i += 1;
                if !row_active {
                    continue;
                }
                let post_gated = p.when == When::PostSpike;
                let add = |a: &mut i64, value: i64| *a = (*a + value).clamp(ACCUMULATOR_MIN, ACCUMULATOR_MAX);
                if p.gathered.is_empty() {
                    if post_gated {
                        for (a, &t) in acc.iter_mut().zip(ty) {
                            add(a, if t > 0 { partial } else { 0 });
                        }
                    } else {
                        acc.iter_mut().for_each(|a| add(a, partial));
                    }
                    continue;
                }
                let mac = &mut mac[..n];
                mac.fill(partial);
                let h_row = if p.when == When::PreSpike { tx } else { banks.t_epoch };
                for f in &p.gathered {
                    match f.source {
                        Source::PostSpike => {
                            for (m, &t) in mac.iter_mut().zip(ty) {
                                *m = m.wrapping_mul(f.value(i64::from(t > 0)));
                            }
                        }
                        Source::PostTrace { offset } if post_gated => {
                            for ((m, &b), &t) in mac.iter_mut().zip(post_base).zip(ty) {
                                *m = m.wrapping_mul(f.value(i64::from(banks.post_history[b + offset + t])));
                            }
                        }
                        Source::PostTrace { offset } => {
                            for (m, &b) in mac.iter_mut().zip(post_base) {
                                *m = m
                                    .wrapping_mul(f.value(i64::from(banks.post_history[b + offset + h_row])));
                            }
                        }
                        // Gathered only in y0 products: read at the post spike's time.
                        Source::PreTrace { offset } => {
                            let history = &banks.pre_history[pre_base + offset..];
                            for (m, &t) in mac.iter_mut().zip(ty) {
                                *m = m.wrapping_mul(f.value(i64::from(history[t])));
                            }
                        }
                        source => {
                            for (m, &s) in mac.iter_mut().zip(js) {
                                *m = m.wrapping_mul(f.value(read(source, s)));
                            }
                        }
                    }
                }
                if post_gated {
                    for ((a, &m), &t) in acc.iter_mut().zip(mac.iter()).zip(ty) {
                        add(a, if t > 0 { p.finish(m) } else { 0 });
                    }
                } else {
                    for (a, &m) in acc.iter_mut().zip(mac.iter()) {
                        add(a, p.finish(m));
                    }
                }
            }
        }
        match self.rules.as_slice() {
            // One rule (the common case): its constants stay in registers over the batch.
            [rule] => {
                let rule = *rule_constants(rule);
                for (&s, &acc) in js.iter().zip(accs.iter()) {
                    round_and_write(&rule, acc, s as usize, synapses, carry);
                }
            }
            rules => {
                for (j, &s) in js.iter().enumerate() {
                    for (rule, acc) in rules.iter().zip(accs.chunks_exact(KERNEL_BATCH)) {
                        round_and_write(rule_constants(rule), acc[j], s as usize, synapses, carry);
                    }
                }
            }
        }
    }

    /// History length the kernel was compiled for (the engine's `t_epoch + 1`).
    pub(super) fn history_len(&self) -> usize {
        self.history_len
    }
}

fn rule_constants(rule: &KernelRule) -> &RuleRounding {
    &rule.rounding
}

/// Sign-mode saturation, stochastic rounding of `acc / 128` to the grid, clip, write.
#[inline(always)]
fn round_and_write(
    rule: &RuleRounding,
    acc: i64,
    s: usize,
    synapses: &mut super::engine::PlasticSynapses<'_>,
    carry: &mut impl Carry,
) {
    let v = round(rule, acc, s, carry);
    match rule.target {
        RuleTarget::Dw => synapses.weight_mant[s] = v as i16,
        RuleTarget::Dd => {
            if let Some(d) = synapses.delay.get_mut(s) {
                *d = v.clamp(0, i64::from(u8::MAX)) as u8;
            }
        }
        RuleTarget::Dt => {
            if let Some(t) = synapses.tag.get_mut(s) {
                *t = v as i16;
            }
        }
    }
}

/// Sign-mode saturation, stochastic rounding of `acc / 128` to the grid, clip.
#[inline(always)]
fn round(rule: &RuleRounding, acc: i64, s: usize, carry: &mut impl Carry) -> i64 {
    let acc = acc.clamp(rule.acc_lo, rule.acc_hi);
    let whole = acc >> rule.unit_bits;
    let remainder = acc & ((1i64 << rule.unit_bits) - 1);
    let carried = if remainder == 0 {
        whole
    } else {
        let target = rule.target;
        let site = || RandomSite::Synaptic { target, synapse: s };
        whole + carry.fixed(site, remainder as u64, rule.unit_bits)
    };
    (carried << rule.grid_bits).clamp(rule.lo, rule.hi)
}
