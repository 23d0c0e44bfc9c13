//! The on-chip learning engine (Loihi 1 by default).
//!
//! One engine with shared parts: the rule [`microcode::Program`], the epoch clock
//! ([`EpochClock`]), the trace state (x1 x2 per input axon, y1 y2 y3 per compartment, r0/r1 per
//! reinforcement channel, 7-bit saturating with an 8-bit impulse fraction and stochastic
//! rounding), and per-profile [`Strategies`] for trace granularity, product evaluation and
//! rounding. Three profiles run on it: bmu's `loihi1` default, `brian2loihi` and
//! `lava_bitapprox` (the references of `learning-oracle/1`). nengo-loihi's PES rule is a further
//! learner over the same clock ([`PesLearner`]).
//!
//! Fixed-point profiles with per-neuron traces (`loihi1`, `lava_bitapprox`) evaluate their rules
//! through a batched per-row kernel compiled once per engine; it gives the general interpreter's
//! values and draws exactly (a proptest compares the two), and the interpreter still runs every
//! other shape.
//!
//! The engine owns no randomness: every stochastic rounding asks a [`LearningRandomness`], which
//! the chip backs with its core PRNG and the conformance replayer with recorded values. It owns
//! no synapse table either: it updates a [`PlasticSynapses`] view of the core's table, so a
//! non-plastic synapse is never touched and cores without a profile pay nothing.

mod engine;
mod error;
mod evaluate;
mod kernel;
mod pes;
mod profile;
mod random;
pub(crate) mod runtime;
mod schedule;
mod trace;

pub use engine::{EngineShape, LearningEngine, PlasticSynapses, SeenRecord};
pub use error::LearningError;
pub use evaluate::{
    product_f64, product_fixed, rule_f64, rule_fixed, ACCUMULATOR_BITS, ACCUMULATOR_FRACTION_BITS,
    ACCUMULATOR_MAX, ACCUMULATOR_MIN, OFFSET_RANGE,
};
pub use pes::{stochastic_round, PesError, PesLearner, PesParams, PesStep, PES_TRACE_MAX};
pub use profile::{
    Evaluation, LearningProfile, ProfileKind, RewardChannelIdx, Rounding, SignMode, Strategies, TimeCounter,
    TraceDecay, TraceGranularity, TraceKind, TraceParams, TraceSet, WeightFormat, MAX_WEIGHT_BITS,
};
pub use random::{LearningRandomness, RandomSite, StochasticRounding};
pub use schedule::{EpochClock, MAX_T_EPOCH};
pub use trace::{
    brian_decay_factor, saturate, DecayStep, Impulse, TraceRule, DECAY_FRACTION_BITS, IMPULSE_FRACTION_BITS,
    TRACE_BITS, TRACE_MAX,
};

#[cfg(test)]
mod kernel_tests;
#[cfg(test)]
mod tests;
