//! What probes record.

use compiler::ProbeKind;

/// One spike: the step it happened in (1-based) and its time, which under
/// [`crate::LifStepping::Exact`] lies inside the step (nengo's fractional spike timing).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SpikeEvent {
    pub step: u64,
    /// Index into the probe's neuron list.
    pub probed_index: usize,
    /// Seconds since the simulation's start (or last reset).
    pub time: f64,
}

/// The recording of one probe since the simulation's start (or last reset).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ProbeRecord {
    pub label: String,
    pub kind: ProbeKind,
    pub population: String,
    /// The population's neuron indices recorded, in probe order.
    pub neurons: Vec<usize>,
    /// Steps recorded.
    pub steps: u64,
    /// Voltage or current probes: `steps x neurons.len()` values, step-major (after each step).
    pub samples: Vec<f64>,
    /// Spike probes: every spike of a probed neuron, in step order.
    pub spikes: Vec<SpikeEvent>,
}

impl ProbeRecord {
    pub(crate) fn new(label: String, kind: ProbeKind, population: String, neurons: Vec<usize>) -> Self {
        ProbeRecord { label, kind, population, neurons, steps: 0, samples: Vec::new(), spikes: Vec::new() }
    }

    pub(crate) fn clear(&mut self) {
        self.steps = 0;
        self.samples.clear();
        self.spikes.clear();
    }

    /// A voltage or current sample: probed neuron `probed_index` after step `step` (1-based).
    pub fn sample(&self, step: u64, probed_index: usize) -> Option<f64> {
        if step == 0 || step > self.steps || probed_index >= self.neurons.len() {
            return None;
        }
        self.samples.get((step - 1) as usize * self.neurons.len() + probed_index).copied()
    }

    /// Spike counts per probed neuron.
    pub fn spike_counts(&self) -> Vec<u64> {
        let mut counts = vec![0u64; self.neurons.len()];
        for s in &self.spikes {
            counts[s.probed_index] += 1;
        }
        counts
    }
}
