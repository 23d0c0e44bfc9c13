//! Float blocks to the chip's integers, exactly as nengo-loihi 1.1's discretizer does it
//! (`discretize_block`): the same branches, the same float32 steps (numpy 1.x casting), the same
//! left-to-right evaluation and round-half-to-even. docs/compiler.md lists every step.

// Negated comparisons are deliberate: they also reject NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use serde::{Deserialize, Serialize};

use crate::block::{
    Block, Compartments, FloatBlock, FloatCompartments, FloatLearning, FloatSynapse, Learning, PesParams,
    Synapse, SynapseGroup, WeightEntry, VTH_EXP,
};
use crate::numeric::{decay_magnitude, round_f32, round_f64, shift_i32};

/// Decay constants are 12-bit fractions of 4096.
pub const DECAY_BITS: u32 = 12;
/// Largest decay constant.
pub const MAX_DECAY: i32 = (1 << DECAY_BITS) - 1;
/// Synaptic accumulator width (magnitude bits, sign not included).
pub const Q_BITS: u32 = 21;
pub const VTH_MANT_MAX: i64 = (1 << 17) - 1;
pub const VTH_MAX: i64 = VTH_MANT_MAX << VTH_EXP;
pub const BIAS_MANT_MAX: i64 = (1 << 12) - 1;
pub const BIAS_EXP_MAX: i64 = (1 << 3) - 1;
pub const BIAS_MAX: i64 = BIAS_MANT_MAX << BIAS_EXP_MAX;
/// Learning accumulator width (magnitude bits).
pub const LEARN_BITS: i32 = 15;
/// Extra fractional bits of weights during learning.
pub const LEARN_FRAC: u32 = 7;
/// Input magnitude of the decay-series estimate: one full-scale synaptic input.
const DECAY_SERIES_X0: f64 = (1_u64 << Q_BITS) as f64;
/// Scaling is allowed only above half a decay unit (nengo-loihi's `DECAY_SCALE_TH`).
pub const DECAY_SCALE_THRESHOLD: f64 = 0.5 / 4096.0;
/// The weight range the largest weight is scaled to.
const WEIGHT_FULL_SCALE: f64 = 255.0;
/// PES epochs, hard-wired in nengo-loihi.
pub const PES_TRAIN_EPOCH: u32 = 2;
pub const PES_LEARN_EPOCH: u32 = 4;
/// Largest trace increment integer part.
const TRACE_MAG_INT_MAX: i64 = 127;

/// Learning factors lose this many bits to overflow (nengo-loihi's `learn_overflow_bits(2)`).
pub fn learn_overflow_bits(n_factors: i32) -> i32 {
    const FACTOR_BITS: i32 = 7;
    const MANTISSA_BITS: i32 = 3;
    FACTOR_BITS * n_factors + MANTISSA_BITS - LEARN_BITS
}

/// Which scaling branch the discretizer took.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ScaleBranch {
    /// Scaled from the largest weight.
    Weights,
    /// No weights: scaled from the largest bias.
    Bias,
    /// Neither weights nor bias: scaled from the threshold.
    Threshold,
}

/// The weight scale: a scalar under [`ScaleBranch::Weights`], one value per compartment otherwise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum WeightScale {
    Scalar(f64),
    PerCompartment(Vec<f64>),
}

impl WeightScale {
    pub fn values(&self) -> Vec<f64> {
        match self {
            WeightScale::Scalar(s) => vec![*s],
            WeightScale::PerCompartment(v) => v.clone(),
        }
    }
}

/// The discretizer's intermediates (nengo-loihi's `discretize_info`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DiscretizeInfo {
    pub branch: ScaleBranch,
    /// Largest |weight| over the block's synapses (a float32 value).
    pub w_max: f64,
    pub w_exp: i32,
    pub v_scale: f64,
    /// One value per compartment, or a single value when nengo-loihi's scale is a scalar (bias branch).
    pub b_scale: Vec<f64>,
    pub w_scale: WeightScale,
    pub synapse_weight_exp: Vec<i32>,
}

/// A discretization failure, naming the block.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("block '{label}': {reason}")]
pub struct DiscretizeError {
    pub label: String,
    pub reason: String,
}

/// The result of discretizing one block.
#[derive(Debug, Clone, PartialEq)]
pub struct Discretized {
    pub block: Block,
    pub info: DiscretizeInfo,
    /// nengo-loihi's warnings, each message once.
    pub warnings: Vec<String>,
}

fn warn(warnings: &mut Vec<String>, message: String) {
    if !warnings.contains(&message) {
        warnings.push(message);
    }
}

/// Discretizes one block. `learning_index` is the number of learning synapses in earlier blocks.
pub fn discretize_block(fb: &FloatBlock, learning_index: usize) -> Result<Discretized, DiscretizeError> {
    let err = |reason: String| DiscretizeError { label: fb.label.clone(), reason };
    let c = &fb.compartments;
    let n = c.len();
    let mut warnings = Vec::new();

    // w_max stays a float32 scalar in nengo-loihi.
    let w_max: f32 = fb.synapses.iter().map(max_abs_weight).fold(f32::NEG_INFINITY, f32::max);
    let w_max = if fb.synapses.is_empty() { 0.0 } else { w_max };

    // Step 1: decays, computed in float32.
    let decay_u: Vec<i32> = c
        .decay_u
        .iter()
        .map(|&d| round_f32((d * MAX_DECAY as f32 - 1.0).clamp(0.0, MAX_DECAY as f32)) as i32)
        .collect();
    let decay_v: Vec<i32> = c.decay_v.iter().map(|&d| round_f32(d * MAX_DECAY as f32) as i32).collect();

    // Step 2: the integral factors.
    let u_inf: Vec<f64> = if c.scale_u {
        decay_u.iter().map(|&d| 1.0 / decay_magnitude(d, DECAY_SERIES_X0, DECAY_BITS, 1)).collect()
    } else {
        vec![1.0; n]
    };
    let v_inf: Vec<f64> = if c.scale_v {
        decay_v.iter().map(|&d| 1.0 / decay_magnitude(d, DECAY_SERIES_X0, DECAY_BITS, 0)).collect()
    } else {
        vec![1.0; n]
    };

    // Step 3: scales.
    let b_max: f32 = c.bias.iter().map(|b| b.abs()).fold(0.0_f32, f32::max);
    let vth_max_f = VTH_MAX as f64;
    let bias_max_f = BIAS_MAX as f64;
    let branch;
    let mut w_exp: i32 = 0;
    let v_scale: Vec<f64>;
    let b_scale: Vec<f64>;
    let w_scale: WeightScale;
    let vth_scaled: Vec<f64>;
    // The scaled bias; float32 under the bias branch, float64 otherwise.
    let bias_scaled: Vec<f64>;
    let bias_is_f32;
    if f64::from(w_max) > 1e-8 {
        branch = ScaleBranch::Weights;
        let ws = WEIGHT_FULL_SCALE / f64::from(w_max);
        let s_scale: Vec<f64> = (0..n).map(|i| 1.0 / (u_inf[i] * v_inf[i])).collect();
        let mut found = None;
        for exp in (-7..=0).rev() {
            let scale = 2f64.powi(6 + exp);
            let vs: Vec<f64> = s_scale.iter().map(|s| s * ws * scale).collect();
            let bs: Vec<f64> = (0..n).map(|i| vs[i] * v_inf[i]).collect();
            let vth: Vec<f64> = (0..n).map(|i| round_f64(f64::from(c.vth[i]) * vs[i])).collect();
            let bias: Vec<f64> = (0..n).map(|i| round_f64(f64::from(c.bias[i]) * bs[i])).collect();
            if vth.iter().all(|&v| v <= vth_max_f) && bias.iter().all(|b| b.abs() <= bias_max_f) {
                found = Some((exp, vs, bs, vth, bias));
                break;
            }
        }
        let Some((exp, vs, bs, vth, bias)) = found else {
            return Err(err("could not find an appropriate weight exponent (thresholds or biases too large for the weights)".into()));
        };
        w_exp = exp;
        v_scale = vs;
        b_scale = bs;
        vth_scaled = vth;
        bias_scaled = bias;
        bias_is_f32 = false;
        w_scale = WeightScale::Scalar(ws);
    } else if f64::from(b_max) > 1e-8 {
        branch = ScaleBranch::Bias;
        let mut bs = bias_max_f / f64::from(b_max);
        let mut found = None;
        while bs * f64::from(b_max) > 1.0 {
            let vs: Vec<f64> = v_inf.iter().map(|vi| bs / vi).collect();
            let wsc: Vec<f64> = u_inf.iter().map(|ui| bs * ui / 64.0).collect();
            let vth: Vec<f64> = (0..n).map(|i| round_f64(f64::from(c.vth[i]) * vs[i])).collect();
            let bs32 = bs as f32;
            let bias: Vec<f64> = c.bias.iter().map(|&b| f64::from(round_f32(b * bs32))).collect();
            if vth.iter().all(|&v| v <= vth_max_f) {
                found = Some((vs, wsc, vth, bias));
                break;
            }
            bs /= 2.0;
        }
        let Some((vs, wsc, vth, bias)) = found else {
            return Err(err("could not find an appropriate bias scaling (thresholds too large)".into()));
        };
        v_scale = vs;
        // A scalar under this branch.
        b_scale = vec![bs];
        vth_scaled = vth;
        bias_scaled = bias;
        bias_is_f32 = true;
        w_scale = WeightScale::PerCompartment(wsc);
    } else {
        branch = ScaleBranch::Threshold;
        // Zero weights and biases (e.g. a learning block): keep thresholds low enough that one
        // full synaptic input cannot overflow.
        let vth_max_here = vth_max_f.min(((1_i64 << Q_BITS) - 1) as f64);
        let vth_top = c.vth.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        let vs = vth_max_here / (f64::from(vth_top) + 1.0);
        vth_scaled = c.vth.iter().map(|&v| round_f64(f64::from(v) * vs)).collect();
        b_scale = v_inf.iter().map(|vi| vs * vi).collect();
        bias_scaled = (0..n).map(|i| round_f64(f64::from(c.bias[i]) * b_scale[i])).collect();
        w_scale = WeightScale::PerCompartment((0..n).map(|i| vs * v_inf[i] * u_inf[i] / 64.0).collect());
        v_scale = vec![vs; n];
        bias_is_f32 = false;
    }

    // Step 4: mantissas and exponents.
    let mut vth_mant = Vec::with_capacity(n);
    for &v in &vth_scaled {
        let man = round_f64(v / f64::from(1_u32 << VTH_EXP));
        if !(man > 0.0 && man <= VTH_MANT_MAX as f64) {
            return Err(err(format!(
                "threshold mantissa {man} is outside 1..={VTH_MANT_MAX} (threshold {v} in chip units)"
            )));
        }
        vth_mant.push(man as i32);
    }
    let mut bias_mant = Vec::with_capacity(n);
    let mut bias_exp = Vec::with_capacity(n);
    for &b in &bias_scaled {
        let e = if bias_is_f32 {
            let r = ((b as f32).abs() / BIAS_MANT_MAX as f32).max(1.0);
            r.log2().ceil() as i64
        } else {
            let r = (b.abs() / BIAS_MANT_MAX as f64).max(1.0);
            r.log2().ceil() as i64
        };
        let man = round_f64(b / 2f64.powi(e as i32));
        if !(0..=BIAS_EXP_MAX).contains(&e) || man.abs() > BIAS_MANT_MAX as f64 {
            return Err(err(format!("bias {b} cannot be encoded as mantissa (|m| <= {BIAS_MANT_MAX}) << exponent (0..={BIAS_EXP_MAX})")));
        }
        bias_mant.push(man as i32);
        bias_exp.push(e as i32);
    }

    // Step 5: one voltage scale for the whole block.
    let vs0 = v_scale[0];
    if v_scale.iter().any(|&v| v != vs0) {
        return Err(err("the voltage scale differs between compartments (per-compartment tau_rc with voltage scaling is not supported)".into()));
    }

    // Noise.
    let enable_noise = c.enable_noise.iter().any(|&e| e);
    let noise_exp_f = round_f64((10f64.powf(c.noise_exp) * vs0).log2());
    if enable_noise && noise_exp_f < 1.0 {
        warn(&mut warnings, "Noise amplitude falls below lower limit".into());
    }
    if enable_noise && noise_exp_f > 23.0 {
        warn(&mut warnings, format!("Noise amplitude exceeds upper limit ({} > 23)", noise_exp_f as i64));
    }
    let noise_exp = noise_exp_f.clamp(1.0, 23.0) as i32;
    let noise_mant_offset = round_f64(2.0 * c.noise_offset) as i32;

    // Voltage clamps.
    if c.vmin > 0.0 {
        return Err(err(format!("min_voltage {} must be <= 0", c.vmin)));
    }
    let vmin_scaled = vs0 * c.vmin;
    let vmax_scaled = vs0 * c.vmax;
    let vmin_exp = round_f64((-vmin_scaled + 1.0).log2()).clamp(0.0, 31.0);
    let vmin = (-(2f64.powf(vmin_exp)) + 1.0) as i64;
    let vmax_exp = round_f64(((vmax_scaled + 1.0).log2() - 9.0) * 0.5).clamp(0.0, 7.0);
    let vmax = (2f64.powf(9.0 + 2.0 * vmax_exp) - 1.0) as i64;
    let vmin = i32::try_from(vmin)
        .map_err(|_| err(format!("min_voltage {} scales below the 32-bit voltage range", c.vmin)))?;

    let compartments = Compartments {
        decay_u,
        decay_v,
        vth_mant,
        bias_mant,
        bias_exp,
        refract_delay: c.refract_delay.clone(),
        enable_noise: c.enable_noise.clone(),
        vmin,
        vmax: vmax as i32,
        noise_exp,
        noise_mant_offset,
        noise_at_membrane: c.noise_at_membrane,
    };

    // Step 6: synapses.
    let mut synapses = Vec::with_capacity(fb.synapses.len());
    let mut synapse_weight_exp = Vec::with_capacity(fb.synapses.len());
    let mut next_learning = learning_index;
    for fs in &fb.synapses {
        let s = discretize_synapse(fs, w_max, &w_scale, w_exp, n, &mut next_learning, &mut warnings)
            .map_err(|reason| err(format!("synapse '{}': {reason}", fs.label)))?;
        synapse_weight_exp.push(s.format.weight_exp);
        synapses.push(s);
    }

    let info = DiscretizeInfo {
        branch,
        w_max: f64::from(w_max),
        w_exp,
        v_scale: vs0,
        b_scale,
        w_scale,
        synapse_weight_exp,
    };
    let block = Block { label: fb.label.clone(), compartments, synapses, axons: fb.axons.clone() };
    Ok(Discretized { block, info, warnings })
}

fn max_abs_weight(s: &FloatSynapse) -> f32 {
    s.entries
        .iter()
        .filter(|e| !e.weights.is_empty())
        .map(|e| e.weights.iter().map(|w| w.abs()).fold(0.0_f32, f32::max))
        .fold(f32::NEG_INFINITY, f32::max)
}

pub(crate) fn discretize_synapse(
    fs: &FloatSynapse,
    w_max: f32,
    w_scale: &WeightScale,
    w_exp: i32,
    n_compartments: usize,
    next_learning: &mut usize,
    warnings: &mut Vec<String>,
) -> Result<Synapse, String> {
    let w_max_i = max_abs_weight(fs);
    let pes = match &fs.learning {
        Some(FloatLearning::Pes { learning_rate, tracing_tau, tracing_mag, wgt_exp }) => {
            Some((*learning_rate, *tracing_tau, *tracing_mag, *wgt_exp))
        }
        _ => None,
    };
    let (weight_exp, dw_exp) = if let Some((_, _, _, wgt_exp)) = pes {
        (wgt_exp, w_exp - wgt_exp)
    } else if f64::from(w_max_i) > 1e-16 {
        // float32 division and log2, as numpy does on two float32 scalars.
        let dw = (w_max / w_max_i).log2().floor() as i32;
        (std::cmp::max(w_exp - dw, -6), dw)
    } else {
        (-6, w_exp + 6)
    };
    let mut format = fs.format;
    format.weight_exp = weight_exp;
    let shift = format.shift_bits();
    let mant_max = (1_i32 << (8 - shift).max(0)) - 1;
    let s2 = shift + weight_exp;
    if s2 < 0 && !fs.entries.is_empty() {
        warn(warnings, format!("Lost {} extra bits in weight rounding", -s2));
    }
    let pow_dw = 2f64.powi(dw_exp);
    let scale_unit = 1_i64 << format.real_weight_exp().clamp(0, 62);
    let mut entries = Vec::with_capacity(fs.entries.len());
    for e in &fs.entries {
        let mut out = Vec::with_capacity(e.weights.len());
        for (&w, &idx) in e.weights.iter().zip(&e.indices) {
            let y: f64 = match w_scale {
                WeightScale::Scalar(ws) => {
                    let x = (w * (*ws as f32)) * (pow_dw as f32);
                    f64::from(round_f32(x / 2f32.powi(shift)).clamp(-(mant_max as f32), mant_max as f32))
                }
                WeightScale::PerCompartment(v) => {
                    let ws = *v.get(idx as usize).ok_or_else(|| {
                        format!("target index {idx} is outside the block's {n_compartments} compartments")
                    })?;
                    let x = f64::from(w) * ws * pow_dw;
                    round_f64(x / 2f64.powi(shift)).clamp(-f64::from(mant_max), f64::from(mant_max))
                }
            };
            let mut yi = y as i32;
            if s2 < 0 {
                let p = 2f64.powi(s2);
                yi = (round_f64(f64::from(yi) * p) / p).clamp(-f64::from(mant_max), f64::from(mant_max))
                    as i32;
            }
            let weight = shift_i32(yi, s2).wrapping_shl(6);
            let mant = i64::from(weight).div_euclid(scale_unit);
            if !(-256..=255).contains(&mant) {
                return Err(format!("weight mantissa {mant} is outside -256..=255"));
            }
            out.push(weight);
        }
        entries.push(WeightEntry {
            n_atoms: e.n_atoms,
            n_targets: e.n_targets,
            weights: out,
            indices: e.indices.clone(),
        });
    }

    let learning = match (&fs.learning, pes) {
        (_, Some((learning_rate, tracing_tau, tracing_mag, _))) => {
            let ws_i = match w_scale {
                WeightScale::Scalar(s) => *s,
                WeightScale::PerCompartment(v) => {
                    if v.iter().any(|x| *x != v[0]) {
                        return Err(
                            "a learning synapse needs the same weight scale on every compartment".into()
                        );
                    }
                    v[0]
                }
            };
            let ws = ws_i * pow_dw;
            let mut lr = learning_rate * ws;
            lr *= 2f64.powi(learn_overflow_bits(2));
            let lscale = 2f64.powi(-7) / lr;
            lr *= lscale;
            let mag = tracing_mag / lscale;
            let lr_exp = lr.log2().floor();
            let lr_int = round_f64(lr * 2f64.powf(-lr_exp));
            if !(lr_exp >= -7.0) {
                return Err(format!("learning-rate exponent {lr_exp} is below -7"));
            }
            let mut mag_int = mag.trunc();
            let mut mag_frac = (128.0 * (mag - mag_int)).trunc();
            if mag_int > TRACE_MAG_INT_MAX as f64 {
                warn(warnings, "Trace increment exceeds upper limit (learning rate may be too large)".into());
                mag_int = TRACE_MAG_INT_MAX as f64;
                mag_frac = 127.0;
            }
            let tau = round_f64(tracing_tau) as i64;
            if tau <= 0 {
                return Err(format!("tracing_tau {tracing_tau} must be at least one step"));
            }
            let index = *next_learning;
            *next_learning += 1;
            Some(Learning::Pes(PesParams {
                train_epoch: PES_TRAIN_EPOCH,
                learn_epoch: PES_LEARN_EPOCH,
                tracing_tau: tau,
                tracing_mag: mag_int + mag_frac / 128.0,
                trace_decay: (-(f64::from(PES_TRAIN_EPOCH)) / tau as f64).exp(),
                lr_int: lr_int as i64,
                lr_exp: lr_exp as i64,
                real_weight_exp: format.real_weight_exp(),
                learn_frac: LEARN_FRAC,
                overflow_bits: learn_overflow_bits(2),
                learning_index: index,
                n_errors: n_compartments / 2,
            }))
        }
        (Some(FloatLearning::Rule { rule, reinforcement }), None) => {
            Some(Learning::Rule { rule: rule.clone(), reinforcement: reinforcement.clone() })
        }
        (Some(FloatLearning::Pes { .. }), None) | (None, None) => None,
    };

    Ok(SynapseGroup {
        label: fs.label.clone(),
        n_axons: fs.n_axons,
        entries,
        axon_to_weight_map: fs.axon_to_weight_map.clone(),
        axon_compartment_bases: fs.axon_compartment_bases.clone(),
        pop_type: fs.pop_type,
        format,
        learning,
        delay: fs.delay,
    })
}

/// Neuron kinds nengo-loihi configures compartments for.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum NeuronKind {
    Lif { tau_rc: f64, tau_ref: f64, min_voltage: f64 },
    Relu { tau_ref: f64 },
    NonSpiking,
}

/// Why float compartments cannot be configured.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct ConfigureError(pub String);

/// Float compartments from high-level parameters, as nengo-loihi's `configure_lif`/`relu`/
/// `nonspiking` and `configure_filter` set them (computed in f64, stored as f32).
pub fn configure_compartments(
    kind: NeuronKind,
    n: usize,
    vth: f64,
    bias: &[f64],
    tau_s: Option<f64>,
    dt: f64,
) -> Result<FloatCompartments, ConfigureError> {
    let (decay_v, refract_delay, vmin, scale_v) = match kind {
        NeuronKind::Lif { tau_rc, tau_ref, min_voltage } => {
            let d = (-(-dt / tau_rc).exp_m1()) as f32;
            if !(f64::from(d) > DECAY_SCALE_THRESHOLD) {
                return Err(ConfigureError(format!(
                    "voltage scaling is required with LIF neurons; tau_rc {tau_rc} s is too large for dt {dt} s"
                )));
            }
            (d, (round_f64(tau_ref / dt) + 1.0) as i32, min_voltage, true)
        }
        NeuronKind::Relu { tau_ref } => (0.0, (round_f64(tau_ref / dt) + 1.0) as i32, 0.0, false),
        NeuronKind::NonSpiking => (1.0, 1, 0.0, false),
    };
    let decay_u = match tau_s {
        None => 1.0_f32,
        Some(0.0) => 1.0,
        Some(t) => (-(-dt / t).exp_m1()) as f32,
    };
    if !(f64::from(decay_u) > DECAY_SCALE_THRESHOLD) {
        return Err(ConfigureError(format!(
            "current scaling is required; the synapse time constant {} s is too large for dt {dt} s",
            tau_s.unwrap_or(0.0)
        )));
    }
    Ok(FloatCompartments {
        decay_u: vec![decay_u; n],
        decay_v: vec![decay_v; n],
        vth: vec![vth as f32; n],
        bias: bias.iter().map(|&b| b as f32).collect(),
        refract_delay: vec![refract_delay; n],
        enable_noise: vec![false; n],
        scale_u: true,
        scale_v,
        vmin,
        vmax: f64::INFINITY,
        noise_exp: 0.0,
        noise_offset: 0.0,
        noise_at_membrane: 0,
    })
}
