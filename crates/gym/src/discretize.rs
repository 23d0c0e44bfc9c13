//! Linear state bins and the labels the paper writes (`3_4_6_5_`).

use std::fmt;

use crate::agent::Obs;

/// Number of state variables of CartPole.
pub const STATE_DIMS: usize = 4;

/// How each observation component is cut into bins: `bins[d]` equal bins over
/// `[-half_ranges[d], +half_ranges[d]]`, values outside clamped to the first or last bin.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DiscretizerConfig {
    pub bins: [u16; STATE_DIMS],
    pub half_ranges: [f64; STATE_DIMS],
}

impl Default for DiscretizerConfig {
    /// 10 bins over ±4.8, ±3.0, ±0.418, ±3.5. The θ range follows from the paper's example label
    /// `3_4_6_5_` at θ ≈ 0.0836 (bin 6 of 10 over ±0.418).
    fn default() -> Self {
        DiscretizerConfig { bins: [10; STATE_DIMS], half_ranges: [4.8, 3.0, 0.418, 3.5] }
    }
}

/// A discretized state: one bin index per component.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize)]
pub struct StateLabel(pub [u16; STATE_DIMS]);

impl fmt::Display for StateLabel {
    /// The paper's form: every index followed by `_`, e.g. `3_4_6_5_`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for index in self.0 {
            write!(f, "{index}_")?;
        }
        Ok(())
    }
}

/// Why a [`DiscretizerConfig`] was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DiscretizerError {
    #[error("state component {component}: the bin count must be at least 1, got 0")]
    NoBins { component: usize },
    #[error("state component {component}: the half-range must be finite and > 0, got {half_range}")]
    BadHalfRange { component: usize, half_range: f64 },
}

/// Maps an observation to its [`StateLabel`] with TRAINING.md's exact expression.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Discretizer {
    config: DiscretizerConfig,
}

impl Discretizer {
    pub fn new(config: DiscretizerConfig) -> Result<Self, DiscretizerError> {
        for component in 0..STATE_DIMS {
            if config.bins[component] == 0 {
                return Err(DiscretizerError::NoBins { component });
            }
            let half_range = config.half_ranges[component];
            if !(half_range.is_finite() && half_range > 0.0) {
                return Err(DiscretizerError::BadHalfRange { component, half_range });
            }
        }
        Ok(Discretizer { config })
    }

    pub fn config(&self) -> &DiscretizerConfig {
        &self.config
    }

    /// The bin of one component: `floor(((o + L) / (L + L)) * n)` clamped to `0..n`, with `o` the
    /// float32 observation widened to f64. This exact expression matters: `(o + L) * (n / 2L)`
    /// rounds differently at bin edges. NaN lands in bin 0.
    pub fn bin(&self, component: usize, value: f32) -> u16 {
        let half_range = self.config.half_ranges[component];
        let n_bins = self.config.bins[component];
        let scaled = (((value as f64) + half_range) / (half_range + half_range)) * f64::from(n_bins);
        let index = scaled.floor();
        if index.is_nan() || index < 0.0 {
            0
        } else if index >= f64::from(n_bins - 1) {
            n_bins - 1
        } else {
            index as u16
        }
    }

    pub fn label(&self, obs: &Obs) -> StateLabel {
        let mut label = [0u16; STATE_DIMS];
        for (component, index) in label.iter_mut().enumerate() {
            *index = self.bin(component, obs[component]);
        }
        StateLabel(label)
    }

    /// The number of distinct labels (the product of the bin counts).
    pub fn n_labels(&self) -> u64 {
        self.config.bins.iter().map(|&b| u64::from(b)).product()
    }

    /// The label's row in a dense table, mixed radix with component 0 most significant.
    pub fn dense_index(&self, label: &StateLabel) -> u64 {
        let mut index = 0u64;
        for component in 0..STATE_DIMS {
            index = index * u64::from(self.config.bins[component]) + u64::from(label.0[component]);
        }
        index
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_example_label() {
        let d = Discretizer::default();
        // θ = 0.0836 is exactly the lower edge of bin 6 over ±0.418 (f32 rounding puts it just below),
        // so the paper's "θ ≈ 0.0836" means a value just above it.
        let label = d.label(&[-1.0, -0.5, 0.0840, 0.1]);
        assert_eq!(d.bin(2, 0.0836), 5);
        assert_eq!(label.to_string(), "3_4_6_5_");
    }

    #[test]
    fn clamps_and_edges() {
        let d = Discretizer::default();
        assert_eq!(d.bin(0, 100.0), 9);
        assert_eq!(d.bin(0, -100.0), 0);
        assert_eq!(d.bin(0, 4.8), 9);
        assert_eq!(d.bin(0, 0.0), 5);
        assert_eq!(d.bin(0, f32::NAN), 0);
        assert_eq!(d.n_labels(), 10_000);
        assert_eq!(d.dense_index(&StateLabel([9, 9, 9, 9])), 9_999);
    }

    #[test]
    fn rejects_bad_configs() {
        let mut c = DiscretizerConfig::default();
        c.bins[2] = 0;
        assert_eq!(Discretizer::new(c), Err(DiscretizerError::NoBins { component: 2 }));
        let mut c = DiscretizerConfig::default();
        c.half_ranges[1] = -1.0;
        assert!(Discretizer::new(c).is_err());
    }
}
