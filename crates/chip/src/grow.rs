//! Growth of a running core beyond single tables: learning profiles, reinforcement channels,
//! reward outputs and batched table appends. Every change goes through the board's checked
//! `modify_core` (a copy of the image is changed, checked against the chip config and only then
//! installed), so a refused change leaves the board as it was.
//!
//! Visibility: like every growth, a change made after step t is used from step t+1 on. A learning
//! engine whose profile or plastic synapses change is rebuilt: its epoch clock starts at the next
//! step and its traces at 0 (engines whose layout is unchanged keep their state).

use crate::board::Board;
use crate::error::ChipError;
use crate::ids::{AxonIdx, CompartmentIdx, CoreSlot, SynapseEntryIdx};
use crate::image::{AxonTarget, InputAxon, RewardOutput, SynapseEntry};
use crate::learning::{LearningProfile, RewardChannelIdx};

/// Synapses appended to one row (`atom`) of a synapse entry: `targets[k]` gets `weight_mant[k]`
/// (and `delays[k]`, or 0 when `delays` is empty).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RowExtension {
    pub entry: SynapseEntryIdx,
    pub atom: u16,
    pub targets: Vec<u16>,
    pub weight_mant: Vec<i16>,
    pub delays: Vec<u8>,
}

impl Board {
    /// Adds a learning profile to a core and returns its index (what a plastic synapse group
    /// names in `learning_profile`). A profile reading a reinforcement channel needs the channel
    /// first ([`Board::add_reward_channel`]).
    pub fn add_learning_profile(
        &mut self,
        core: CoreSlot,
        profile: LearningProfile,
    ) -> Result<u8, ChipError> {
        self.modify_core(core, |img| {
            let index = u8::try_from(img.learning_profiles.len()).map_err(|_| ChipError::InvalidImage {
                object: img.address.to_string(),
                message: format!(
                    "{} learning profiles: the index does not fit 8 bits",
                    img.learning_profiles.len()
                ),
            })?;
            img.learning_profiles.push(profile);
            Ok(index)
        })
    }

    /// Adds one reinforcement channel to a core and returns it.
    pub fn add_reward_channel(&mut self, core: CoreSlot) -> Result<RewardChannelIdx, ChipError> {
        self.modify_core(core, |img| {
            img.reward_channels += 1;
            Ok(RewardChannelIdx(img.reward_channels - 1))
        })
    }

    /// Makes compartments of core `core` send their spikes as r0 reward spikes to reinforcement
    /// channels (each output names its destination core and channel, which must exist).
    pub fn add_reward_outputs(&mut self, core: CoreSlot, outputs: &[RewardOutput]) -> Result<(), ChipError> {
        self.modify_core(core, |img| {
            img.reward_outputs.extend_from_slice(outputs);
            Ok(())
        })
    }

    /// Appends synapse entries to a core in one checked change; returns the index of the first.
    pub fn add_synapse_entries(
        &mut self,
        core: CoreSlot,
        entries: Vec<SynapseEntry>,
    ) -> Result<SynapseEntryIdx, ChipError> {
        self.modify_core(core, |img| {
            let first = SynapseEntryIdx(img.synapse_entries.len() as u32);
            img.synapse_entries.extend(entries);
            Ok(first)
        })
    }

    /// Appends input axons to a core in one checked change; returns the index of the first.
    pub fn add_input_axons(&mut self, core: CoreSlot, axons: Vec<InputAxon>) -> Result<AxonIdx, ChipError> {
        self.modify_core(core, |img| {
            let first = AxonIdx(img.input_axons.len() as u32);
            img.input_axons.extend(axons);
            Ok(first)
        })
    }

    /// Appends output-axon destinations to compartments of a core in one checked change.
    pub fn add_output_axons(
        &mut self,
        core: CoreSlot,
        outputs: &[(CompartmentIdx, AxonTarget)],
    ) -> Result<(), ChipError> {
        self.modify_core(core, |img| {
            let address = img.address;
            for &(cx, target) in outputs {
                let outs = img.output_axons.get_mut(cx.index()).ok_or_else(|| ChipError::InvalidImage {
                    object: address.to_string(),
                    message: format!("compartment {cx} does not exist"),
                })?;
                outs.push(target);
            }
            Ok(())
        })
    }

    /// Appends synapses to rows of existing entries in one checked change (a block that grows in
    /// place gets its new compartments into the entries of its existing inputs).
    pub fn extend_synapse_rows(&mut self, core: CoreSlot, rows: &[RowExtension]) -> Result<(), ChipError> {
        self.modify_core(core, |img| {
            let address = img.address;
            for x in rows {
                if x.targets.len() != x.weight_mant.len()
                    || !(x.delays.is_empty() || x.delays.len() == x.targets.len())
                {
                    return Err(ChipError::InvalidImage {
                        object: address.to_string(),
                        message: format!(
                            "row extension of entry {} atom {}: {} targets, {} weights, {} delays",
                            x.entry,
                            x.atom,
                            x.targets.len(),
                            x.weight_mant.len(),
                            x.delays.len()
                        ),
                    });
                }
                let row = img
                    .synapse_entries
                    .get_mut(x.entry.index())
                    .and_then(|e| e.rows.get_mut(usize::from(x.atom)))
                    .ok_or_else(|| ChipError::InvalidImage {
                        object: address.to_string(),
                        message: format!("synapse entry {} atom {} does not exist", x.entry, x.atom),
                    })?;
                let any_delay = x.delays.iter().any(|&d| d != 0);
                if any_delay && row.delays.is_empty() {
                    row.delays = vec![0; row.targets.len()];
                }
                row.targets.extend_from_slice(&x.targets);
                row.weight_mant.extend_from_slice(&x.weight_mant);
                if !row.delays.is_empty() {
                    if x.delays.is_empty() {
                        row.delays.extend(std::iter::repeat_n(0, x.targets.len()));
                    } else {
                        row.delays.extend_from_slice(&x.delays);
                    }
                }
            }
            Ok(())
        })
    }
}
