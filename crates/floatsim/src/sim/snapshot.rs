//! The serde form of a [`Simulator`]: the network as it stands (every object and every weight,
//! gain and bias set since) and the dynamic state (step, per-population state and in-flight input,
//! pushed host spikes, probe records).
//!
//! Reading it back rebuilds the simulator from the network with [`Simulator::new`], which
//! re-derives everything fixed (models, filters, connection rows, name tables, warnings) and checks
//! it like any network, then puts the dynamic state back after checking its shape against the
//! rebuilt objects. Nothing is kept in a hash map, so equal simulators give equal bytes.

use std::borrow::Cow;

use compiler::Network;
use serde::de::Error as _;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use super::{InputState, PopulationState, SimOptions, Simulator};
use crate::probe::SpikeEvent;

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct PopulationDynamics<'a> {
    u: Cow<'a, [f64]>,
    v: Cow<'a, [f64]>,
    refractory_time: Cow<'a, [f64]>,
    refractory_steps: Cow<'a, [u32]>,
    spiked: Cow<'a, [bool]>,
    spike_offset: Cow<'a, [f64]>,
    pending: Cow<'a, [Vec<f64>]>,
    head: usize,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ProbeDynamics<'a> {
    steps: u64,
    samples: Cow<'a, [f64]>,
    spikes: Cow<'a, [SpikeEvent]>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SimulatorForm<'a> {
    options: SimOptions,
    network: Cow<'a, Network>,
    step: u64,
    populations: Vec<PopulationDynamics<'a>>,
    /// Per input (in order), the host spikes pushed since the last step (empty for other kinds).
    host_pushed: Vec<Cow<'a, [usize]>>,
    probes: Vec<ProbeDynamics<'a>>,
}

impl Serialize for Simulator {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let populations = self
            .populations
            .iter()
            .map(|p| PopulationDynamics {
                u: Cow::Borrowed(&p.u),
                v: Cow::Borrowed(&p.v),
                refractory_time: Cow::Borrowed(&p.refractory_time),
                refractory_steps: Cow::Borrowed(&p.refractory_steps),
                spiked: Cow::Borrowed(&p.spiked),
                spike_offset: Cow::Borrowed(&p.spike_offset),
                pending: Cow::Borrowed(&p.pending),
                head: p.head,
            })
            .collect();
        let host_pushed = self
            .inputs
            .iter()
            .map(|i| match i {
                InputState::Host { pushed, .. } => Cow::Borrowed(&pushed[..]),
                _ => Cow::Borrowed(&[][..]),
            })
            .collect();
        let probes = self
            .probes
            .iter()
            .map(|(_, r)| ProbeDynamics {
                steps: r.steps,
                samples: Cow::Borrowed(&r.samples),
                spikes: Cow::Borrowed(&r.spikes),
            })
            .collect();
        SimulatorForm {
            options: self.options,
            network: Cow::Borrowed(&self.network),
            step: self.step,
            populations,
            host_pushed,
            probes,
        }
        .serialize(serializer)
    }
}

impl<'de> Deserialize<'de> for Simulator {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let form = SimulatorForm::deserialize(deserializer)?;
        restore(form).map_err(|m| D::Error::custom(format!("float simulator state: {m}")))
    }
}

/// The most sources one input of a restored network may have. Rebuilding allocates per source
/// (connection rows, regular inputs' spikes), so the size is checked before, not trusted.
pub(crate) const MAX_RESTORED_INPUT_SOURCES: usize = 1 << 24;

fn restore(form: SimulatorForm<'_>) -> Result<Simulator, String> {
    // Sizes before any allocation: every population's neurons must be the state vectors the
    // payload holds (so they are bounded by its length), every input's sources below the limit.
    let populations = &form.network.populations;
    if populations.len() != form.populations.len() {
        return Err(format!(
            "{} population states for {} populations",
            form.populations.len(),
            populations.len()
        ));
    }
    for (p, d) in populations.iter().zip(&form.populations) {
        if p.n_neurons != d.u.len() {
            return Err(format!(
                "population '{}': {} neurons but {} states",
                p.label,
                p.n_neurons,
                d.u.len()
            ));
        }
    }
    if let Some(i) = form.network.inputs.iter().find(|i| i.n_outputs > MAX_RESTORED_INPUT_SOURCES) {
        return Err(format!(
            "input '{}': {} sources, more than the {MAX_RESTORED_INPUT_SOURCES} a restored simulator allows",
            i.label, i.n_outputs
        ));
    }
    let mut sim = Simulator::new(&form.network, form.options).map_err(|e| e.to_string())?;
    sim.step = form.step;
    if form.populations.len() != sim.populations.len() {
        return Err(format!(
            "{} population states for {} populations",
            form.populations.len(),
            sim.populations.len()
        ));
    }
    for (k, (pop, d)) in sim.populations.iter_mut().zip(form.populations).enumerate() {
        put_population(pop, d).map_err(|m| format!("population {k}: {m}"))?;
    }
    if form.host_pushed.len() != sim.inputs.len() {
        return Err(format!("{} pushed-spike lists for {} inputs", form.host_pushed.len(), sim.inputs.len()));
    }
    for (k, (input, list)) in sim.inputs.iter_mut().zip(form.host_pushed).enumerate() {
        match input {
            InputState::Host { n, pushed } => {
                if let Some(bad) = list.iter().find(|&&s| s >= *n) {
                    return Err(format!("input {k}: pushed source {bad} of {n}"));
                }
                *pushed = list.into_owned();
            }
            _ if list.is_empty() => {}
            _ => return Err(format!("input {k} is not a host input but has pushed spikes")),
        }
    }
    if form.probes.len() != sim.probes.len() {
        return Err(format!("{} probe records for {} probes", form.probes.len(), sim.probes.len()));
    }
    for (k, ((_, record), d)) in sim.probes.iter_mut().zip(form.probes).enumerate() {
        let width = record.neurons.len() as u64;
        let samples_expected = match record.kind {
            compiler::ProbeKind::Spikes => 0,
            compiler::ProbeKind::Voltage | compiler::ProbeKind::Current => d.steps.saturating_mul(width),
        };
        if d.steps > sim.step || d.samples.len() as u64 != samples_expected {
            return Err(format!(
                "probe {k}: {} samples over {} steps do not fit it",
                d.samples.len(),
                d.steps
            ));
        }
        if d.spikes.iter().any(|s| s.probed_index as u64 >= width || s.step == 0 || s.step > sim.step) {
            return Err(format!("probe {k}: a spike names a neuron or step it does not record"));
        }
        record.steps = d.steps;
        record.samples = d.samples.into_owned();
        record.spikes = d.spikes.into_owned();
    }
    Ok(sim)
}

fn put_population(pop: &mut PopulationState, d: PopulationDynamics<'_>) -> Result<(), String> {
    let n = pop.n;
    let lengths = [
        d.u.len(),
        d.v.len(),
        d.refractory_time.len(),
        d.refractory_steps.len(),
        d.spiked.len(),
        d.spike_offset.len(),
    ];
    if lengths.iter().any(|&l| l != n) {
        return Err(format!("state vectors of lengths {lengths:?} for {n} neurons"));
    }
    if d.pending.len() != pop.pending.len() || d.pending.iter().any(|slot| slot.len() != n) {
        return Err(format!(
            "an input ring of {} slots where the connections need {}",
            d.pending.len(),
            pop.pending.len()
        ));
    }
    if d.head >= pop.pending.len() {
        return Err(format!("ring head {} of {} slots", d.head, pop.pending.len()));
    }
    pop.u = d.u.into_owned();
    pop.v = d.v.into_owned();
    pop.refractory_time = d.refractory_time.into_owned();
    pop.refractory_steps = d.refractory_steps.into_owned();
    pop.spiked = d.spiked.into_owned();
    pop.spike_offset = d.spike_offset.into_owned();
    pop.pending = d.pending.into_owned();
    pop.head = d.head;
    Ok(())
}
