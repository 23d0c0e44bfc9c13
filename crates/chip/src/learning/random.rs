//! Where the learning engine's stochastic rounding gets its randomness.
//!
//! The engine never owns a generator. At every rounding decision it asks a [`LearningRandomness`]
//! for the carry, naming the site. The chip answers from its per-core hardware PRNG
//! ([`StochasticRounding`]); the conformance replayer answers with the values a reference recorded.

use microcode::RuleTarget;

use super::profile::TraceKind;

/// A stochastic-rounding decision of the engine.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RandomSite {
    /// One step of a trace's decay. `owner` is the axon, compartment, reinforcement channel, or
    /// (per-synapse profiles) the synapse.
    TraceDecay { trace: TraceKind, owner: usize },
    /// A spike's impulse added while the epoch's trace history is rebuilt.
    TraceImpulse { trace: TraceKind, owner: usize },
    /// The impulse of a second (or later) spike in one epoch, added when it arrives.
    RepeatedSpikeImpulse { trace: TraceKind, owner: usize },
    /// The rounding of a synaptic variable's update (`target` names the rule).
    Synaptic { target: RuleTarget, synapse: usize },
}

/// A source of stochastic-rounding carries.
pub trait LearningRandomness {
    /// The amount to add when rounding a value whose fractional part is `fraction`, with
    /// `|fraction| < 1`. An unbiased source returns `signum(fraction)` with probability
    /// `|fraction|` and 0 otherwise. `fraction` is negative only at brian2-loihi's weight site.
    /// Every source except brian2-loihi's recorded bits must return 0 for a zero fraction: the
    /// engine skips decisions whose outcome that makes certain (a zero trace stays zero).
    fn carry(&mut self, site: RandomSite, fraction: f64) -> i32;

    /// The uniform 64-bit words behind [`LearningRandomness::carry`], for a source that is
    /// exactly [`StochasticRounding`] over such a stream. The engine's batched kernels then draw
    /// the words themselves and compare in integers: the same decisions from the same words in the
    /// same order, without a double or a dynamic call per decision. `None` (the default) keeps
    /// every decision on `carry`, with its site (recorded randomness).
    fn uniform_words(&mut self) -> Option<&mut dyn FnMut() -> u64> {
        None
    }
}

impl<F: FnMut(RandomSite, f64) -> i32> LearningRandomness for F {
    fn carry(&mut self, site: RandomSite, fraction: f64) -> i32 {
        self(site, fraction)
    }
}

/// Unbiased stochastic rounding from a stream of uniform 64-bit words (the chip's core PRNG).
pub struct StochasticRounding<G: FnMut() -> u64>(pub G);

/// Doubles in [0, 1) come from the top 53 bits of a word.
const UNIFORM_BITS: u32 = 53;

impl<G: FnMut() -> u64> LearningRandomness for StochasticRounding<G> {
    fn uniform_words(&mut self) -> Option<&mut dyn FnMut() -> u64> {
        Some(&mut self.0)
    }

    fn carry(&mut self, _site: RandomSite, fraction: f64) -> i32 {
        if fraction == 0.0 {
            // No draw: a value already on the grid consumes nothing from the stream.
            return 0;
        }
        let uniform = ((self.0)() >> (64 - UNIFORM_BITS)) as f64 / (1u64 << UNIFORM_BITS) as f64;
        if uniform < fraction.abs() {
            if fraction < 0.0 {
                -1
            } else {
                1
            }
        } else {
            0
        }
    }
}

/// How the engine's own code asks for a carry: through a [`LearningRandomness`] with the site
/// ([`SiteCarry`]), or straight from a word stream ([`WordCarry`]). Both give the decisions of
/// the source they stand for, draw for draw.
pub(crate) trait Carry {
    /// The carry for the fraction `remainder / 2^bits` (`remainder < 2^bits`, `bits <= 53`).
    fn fixed(&mut self, site: impl FnOnce() -> RandomSite, remainder: u64, bits: u32) -> i64;
    /// The carry for a fraction given as a double, as [`LearningRandomness::carry`].
    fn float(&mut self, site: RandomSite, fraction: f64) -> i32;
    /// Runs `f` with the source as a [`LearningRandomness`] (the general interpreter's path).
    fn with_dyn<R>(&mut self, f: impl FnOnce(&mut dyn LearningRandomness) -> R) -> R;

    /// Runs a hot loop `f` on a source the compiler can keep in registers (a copy of an owned
    /// generator, stored back afterwards); the same decisions as running `f` on `self`.
    #[inline(always)]
    fn localised<R>(&mut self, f: impl FnOnce(&mut Self) -> R) -> R
    where
        Self: Sized,
    {
        f(self)
    }
}

/// Every decision goes to the source's `carry`, with its site; a zero fraction is passed on too
/// (a recorded source may count it).
pub(crate) struct SiteCarry<'a>(pub &'a mut dyn LearningRandomness);

impl Carry for SiteCarry<'_> {
    #[inline]
    fn fixed(&mut self, site: impl FnOnce() -> RandomSite, remainder: u64, bits: u32) -> i64 {
        // remainder < 2^bits <= 2^53: both doubles and the quotient are exact.
        let fraction = remainder as f64 / (1u64 << bits) as f64;
        i64::from(self.0.carry(site(), fraction))
    }

    #[inline]
    fn float(&mut self, site: RandomSite, fraction: f64) -> i32 {
        self.0.carry(site, fraction)
    }

    fn with_dyn<R>(&mut self, f: impl FnOnce(&mut dyn LearningRandomness) -> R) -> R {
        f(&mut *self.0)
    }
}

/// [`StochasticRounding`] over the word stream `G`, with fixed-point fractions compared in
/// integers: `uniform < remainder / 2^bits` with `uniform = (word >> 11) / 2^53` holds exactly
/// when `word >> 11 < remainder << (53 - bits)`, both sides exact. A zero fraction draws nothing.
pub(crate) struct WordCarry<G>(pub G);

impl<G: FnMut() -> u64> Carry for WordCarry<G> {
    #[inline(always)]
    fn fixed(&mut self, _site: impl FnOnce() -> RandomSite, remainder: u64, bits: u32) -> i64 {
        if remainder == 0 {
            return 0;
        }
        i64::from(((self.0)() >> (64 - UNIFORM_BITS)) < (remainder << (UNIFORM_BITS - bits)))
    }

    #[inline]
    fn float(&mut self, site: RandomSite, fraction: f64) -> i32 {
        StochasticRounding(&mut self.0).carry(site, fraction)
    }

    fn with_dyn<R>(&mut self, f: impl FnOnce(&mut dyn LearningRandomness) -> R) -> R {
        f(&mut StochasticRounding(&mut self.0))
    }
}

/// The chip's core PRNG, owned for the duration of a learning step: [`WordCarry`] over
/// `CorePrng::next_u64`, whose hot loops run on a stack copy of the generator
/// ([`Carry::localised`]) so that its state need not go through memory on every draw.
pub(crate) struct PrngCarry(pub crate::prng::CorePrng);

impl Carry for PrngCarry {
    #[inline(always)]
    fn fixed(&mut self, site: impl FnOnce() -> RandomSite, remainder: u64, bits: u32) -> i64 {
        WordCarry(|| self.0.next_u64()).fixed(site, remainder, bits)
    }

    #[inline]
    fn float(&mut self, site: RandomSite, fraction: f64) -> i32 {
        WordCarry(|| self.0.next_u64()).float(site, fraction)
    }

    fn with_dyn<R>(&mut self, f: impl FnOnce(&mut dyn LearningRandomness) -> R) -> R {
        f(&mut StochasticRounding(|| self.0.next_u64()))
    }

    #[inline(always)]
    fn localised<R>(&mut self, f: impl FnOnce(&mut Self) -> R) -> R {
        let mut local = PrngCarry(self.0.clone());
        let result = f(&mut local);
        self.0 = local.0;
        result
    }
}
