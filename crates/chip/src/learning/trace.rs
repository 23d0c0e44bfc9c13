//! Trace arithmetic: 7-bit saturating values, impulses with an 8-bit fraction, and one-step decay
//! with a stochastic carry, in the three flavours the profiles need.

use super::profile::{TraceDecay, TraceKind, TraceParams};
use super::random::{Carry, LearningRandomness, RandomSite, SiteCarry};

/// Trace width (Loihi 1): values saturate at 2^7 - 1.
pub const TRACE_BITS: u32 = microcode::TRACE_BITS;
/// The largest trace value.
pub const TRACE_MAX: u8 = (1u8 << TRACE_BITS) - 1;
/// Fractional bits of a trace impulse.
pub const IMPULSE_FRACTION_BITS: u32 = 8;
/// Fractional bits of the Loihi-1 model's fixed-point decay multiplier.
pub const DECAY_FRACTION_BITS: u32 = 12;

/// An impulse split into its whole part and its `IMPULSE_FRACTION_BITS`-bit fraction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Impulse {
    pub whole: u8,
    /// 0..2^IMPULSE_FRACTION_BITS.
    pub fraction: u32,
}

impl Impulse {
    pub fn from_f64(impulse: f64) -> Self {
        let one = f64::from(1u32 << IMPULSE_FRACTION_BITS);
        let whole = impulse.floor().clamp(0.0, f64::from(TRACE_MAX));
        let fraction = ((impulse - whole) * one).round_ties_even();
        if fraction >= one {
            Impulse { whole: (whole as u8).saturating_add(1).min(TRACE_MAX), fraction: 0 }
        } else {
            Impulse { whole: whole as u8, fraction: fraction.max(0.0) as u32 }
        }
    }

    /// The fraction as a value in [0, 1).
    pub fn fraction_f64(&self) -> f64 {
        f64::from(self.fraction) / f64::from(1u32 << IMPULSE_FRACTION_BITS)
    }

    /// `clip(value + whole + carry, 0, TRACE_MAX)`, the carry drawn at `site`.
    pub fn add_to(&self, value: u8, site: RandomSite, rng: &mut dyn LearningRandomness) -> u8 {
        self.add_with(value, site, &mut SiteCarry(rng))
    }

    /// [`Impulse::add_to`] with the engine's carry source.
    #[inline]
    pub(crate) fn add_with(&self, value: u8, site: RandomSite, carry: &mut impl Carry) -> u8 {
        let carry = carry.fixed(|| site, u64::from(self.fraction), IMPULSE_FRACTION_BITS);
        saturate(i32::from(value) + i32::from(self.whole) + carry as i32)
    }
}

/// Clips to the trace range.
pub fn saturate(value: i32) -> u8 {
    value.clamp(0, i32::from(TRACE_MAX)) as u8
}

/// brian2-loihi's decay factor: `1 - 1/tau` as Brian2 prints it into generated code (`%.15g`).
pub fn brian_decay_factor(tau: u32) -> f64 {
    if tau == 0 {
        return 0.0;
    }
    let exact = 1.0 - 1.0 / f64::from(tau);
    format!("{exact:.14e}").parse().unwrap_or(exact)
}

/// One trace's precomputed decay.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum DecayStep {
    /// `tau = 0`: the value resets to 0 every step.
    Reset,
    /// `floor(v * factor)` (or trunc, the same for v >= 0) plus a carry of the fraction.
    Float { factor: f64 },
    /// `(v * multiplier) >> DECAY_FRACTION_BITS` plus a carry of the fraction.
    Fixed { multiplier: u32 },
}

impl DecayStep {
    pub fn new(model: TraceDecay, params: TraceParams) -> Self {
        if params.tau == 0 {
            return DecayStep::Reset;
        }
        let tau = f64::from(params.tau);
        match model {
            TraceDecay::LavaExp => DecayStep::Float { factor: (-1.0 / tau).exp() },
            TraceDecay::BrianLinear => DecayStep::Float { factor: brian_decay_factor(params.tau) },
            TraceDecay::FixedPointQ12 => DecayStep::Fixed {
                multiplier: ((-1.0 / tau).exp() * f64::from(1u32 << DECAY_FRACTION_BITS)).round() as u32,
            },
        }
    }

    /// Decays `value` by one step.
    pub fn apply(&self, value: u8, trace: TraceKind, owner: usize, rng: &mut dyn LearningRandomness) -> u8 {
        self.apply_with(value, trace, owner, &mut SiteCarry(rng))
    }

    /// [`DecayStep::apply`] with the engine's carry source.
    #[inline]
    pub(crate) fn apply_with(&self, value: u8, trace: TraceKind, owner: usize, carry: &mut impl Carry) -> u8 {
        let site = RandomSite::TraceDecay { trace, owner };
        match *self {
            DecayStep::Reset => 0,
            DecayStep::Float { factor } => {
                let v = factor * f64::from(value);
                let whole = v.floor();
                saturate(whole as i32 + carry.float(site, v - whole))
            }
            DecayStep::Fixed { multiplier } => {
                let product = u32::from(value) * multiplier;
                let whole = product >> DECAY_FRACTION_BITS;
                let remainder = product & ((1 << DECAY_FRACTION_BITS) - 1);
                saturate(
                    whole as i32 + carry.fixed(|| site, u64::from(remainder), DECAY_FRACTION_BITS) as i32,
                )
            }
        }
    }
}

/// One enabled trace: what it is and how it moves.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TraceRule {
    pub kind: TraceKind,
    pub params: TraceParams,
    pub impulse: Impulse,
    pub decay: DecayStep,
}

impl TraceRule {
    pub fn new(kind: TraceKind, params: TraceParams, model: TraceDecay) -> Self {
        TraceRule {
            kind,
            params,
            impulse: Impulse::from_f64(params.impulse),
            decay: DecayStep::new(model, params),
        }
    }
}
