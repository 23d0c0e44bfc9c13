//! A core's learning engines inside the chip's step loop: one [`LearningEngine`] per learning
//! profile of the core, the tables that map the core's flat synapse arrays onto each engine's
//! [`PlasticSynapses`] view, and the reward spikes waiting for the next step.
//!
//! A core without learning profiles has no `CoreLearning` at all, so it pays nothing.

use crate::ids::{AxonIdx, CompartmentIdx};
use crate::image::CoreImage;
use crate::prng::CorePrng;

use super::engine::{EngineShape, LearningEngine, PlasticSynapses};
use super::error::LearningError;
use super::profile::{ProfileKind, RewardChannelIdx};
use super::random::PrngCarry;
use microcode::Variable;

/// Marks a flat synapse row that no plastic profile owns.
const NO_PROFILE: u32 = u32::MAX;

/// The flat-table layout of one profile's plastic synapses; equal layouts keep their engine
/// across a rebuild of the core's tables.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
struct Layout {
    /// Flat synapse index of each plastic synapse.
    flat: Vec<u32>,
    /// The engine's pre index: the plastic row (one input axon and atom) the synapse sits in.
    pre: Vec<AxonIdx>,
    post: Vec<CompartmentIdx>,
    n_rows: usize,
}

/// One profile's engine and its view of the core's synapses.
pub(crate) struct ProfileTable {
    pub engine: LearningEngine,
    layout: Layout,
    /// `Some(start)` when the plastic synapses are exactly `start..start + n` of the flat arrays,
    /// so the engine updates them in place.
    contiguous: Option<usize>,
    /// Loihi 1: `d` is the synapse's delay that delivery reads. Otherwise `d` is a plain variable.
    delay_is_synaptic: bool,
    uses_delay: bool,
    /// Gathered weights (non-contiguous layouts) and the variables only learning has.
    pub(crate) weight: Vec<i16>,
    pub(crate) delay: Vec<u8>,
    pub(crate) tag: Vec<i16>,
}

/// All learning state of one core.
pub(crate) struct CoreLearning {
    pub tables: Vec<ProfileTable>,
    /// Per flat synapse row: the owning profile, or `NO_PROFILE`.
    row_profile: Vec<u32>,
    /// Per flat synapse row: the engine's pre index within its profile.
    row_local: Vec<u32>,
    /// r0 spikes integrated in the running step, and those arriving for the next one.
    pub reward_now: Vec<RewardChannelIdx>,
    pub reward_next: Vec<RewardChannelIdx>,
    /// Whether any Loihi-1 profile writes `d`, so delivery needs the full delay ring.
    pub writes_synaptic_delay: bool,
}

/// What the core's flat tables look like, as far as learning needs them.
pub(crate) struct FlatTables<'a> {
    pub image: &'a CoreImage,
    pub entry_row0: &'a [u32],
    pub row_start: &'a [u32],
    pub syn_target: &'a [u16],
}

impl CoreLearning {
    /// Builds (or, where the layout is unchanged, keeps) the engines of a core. `None` when the
    /// core has no learning profiles.
    pub fn build(
        flat: &FlatTables<'_>,
        n_compartments: usize,
        previous: Option<Box<CoreLearning>>,
    ) -> Result<Option<Box<CoreLearning>>, LearningError> {
        let image = flat.image;
        if image.learning_profiles.is_empty() {
            return Ok(None);
        }
        let n_rows = flat.row_start.len().saturating_sub(1);
        let mut row_profile = vec![NO_PROFILE; n_rows];
        let mut row_local = vec![0u32; n_rows];
        let mut layouts = vec![Layout::default(); image.learning_profiles.len()];
        for axon in &image.input_axons {
            if axon.compartment_base < 0 {
                continue;
            }
            let e = axon.entry.index();
            let Some(entry) = image.synapse_entries.get(e) else { continue };
            let Some(group) = image.synapse_groups.get(entry.group.index()) else { continue };
            let (true, Some(p)) = (group.plastic, group.learning_profile) else { continue };
            let layout = &mut layouts[usize::from(p)];
            for atom in 0..entry.rows.len() {
                let row = flat.entry_row0[e] as usize + atom;
                if row_profile[row] != NO_PROFILE {
                    // check_core refuses a plastic entry shared by two axons; never reached.
                    continue;
                }
                row_profile[row] = u32::from(p);
                row_local[row] = layout.n_rows as u32;
                let (start, end) = (flat.row_start[row] as usize, flat.row_start[row + 1] as usize);
                for s in start..end {
                    layout.flat.push(s as u32);
                    layout.pre.push(AxonIdx(layout.n_rows as u32));
                    let post = axon.compartment_base as u32 + u32::from(flat.syn_target[s]);
                    layout.post.push(CompartmentIdx(post));
                }
                layout.n_rows += 1;
            }
        }
        let mut previous_tables: Vec<Option<ProfileTable>> = match previous {
            Some(p) => p.tables.into_iter().map(Some).collect(),
            None => Vec::new(),
        };
        let mut tables = Vec::with_capacity(layouts.len());
        let mut writes_synaptic_delay = false;
        for (p, (profile, layout)) in image.learning_profiles.iter().zip(layouts).enumerate() {
            let program = &profile.program;
            let delay_is_synaptic = profile.kind == ProfileKind::Loihi1;
            let uses_delay = program.dd.is_some() || program.reads(Variable::D);
            let uses_tag = program.dt.is_some() || program.reads(Variable::T);
            writes_synaptic_delay |= delay_is_synaptic && program.dd.is_some();
            let n = layout.flat.len();
            let kept = previous_tables.get_mut(p).and_then(Option::take).filter(|t| {
                t.layout == layout
                    && t.engine.profile() == profile
                    && t.engine.shape().n_compartments == n_compartments
                    && t.engine.shape().n_reward_channels == image.reward_channels as usize
            });
            if let Some(table) = kept {
                tables.push(table);
                continue;
            }
            let shape = EngineShape {
                n_axons: layout.n_rows,
                n_compartments,
                n_synapses: n,
                n_reward_channels: image.reward_channels as usize,
            };
            let mut engine = LearningEngine::new(profile.clone(), shape)?;
            engine.bind_synapses(&layout.pre, &layout.post)?;
            let contiguous = match layout.flat.first() {
                Some(&first) if layout.flat.windows(2).all(|w| w[1] == w[0] + 1) => Some(first as usize),
                None => Some(0),
                _ => None,
            };
            tables.push(ProfileTable {
                engine,
                contiguous,
                delay_is_synaptic,
                uses_delay,
                weight: if contiguous.is_some() { Vec::new() } else { vec![0; n] },
                delay: if uses_delay && !(delay_is_synaptic && contiguous.is_some()) {
                    vec![0; n]
                } else {
                    Vec::new()
                },
                tag: if uses_tag { vec![0; n] } else { Vec::new() },
                layout,
            });
        }
        Ok(Some(Box::new(CoreLearning {
            tables,
            row_profile,
            row_local,
            reward_now: Vec::new(),
            reward_next: Vec::new(),
            writes_synaptic_delay,
        })))
    }

    /// Lava's one-time truncation of the initial weights of its plastic synapses.
    pub fn prepare_initial_weights(&self, syn_weight: &mut [i16]) {
        for t in &self.tables {
            if t.engine.profile().kind != ProfileKind::LavaBitApprox {
                continue;
            }
            let mut w: Vec<i16> = t.layout.flat.iter().map(|&s| syn_weight[s as usize]).collect();
            t.engine.prepare_initial_weights(&mut w);
            for (&s, &v) in t.layout.flat.iter().zip(&w) {
                syn_weight[s as usize] = v;
            }
        }
    }

    /// The plastic profile owning flat row `row` and the engine's pre index there.
    #[inline]
    pub fn pre_of_row(&self, row: usize) -> Option<(usize, AxonIdx)> {
        match self.row_profile.get(row) {
            Some(&p) if p != NO_PROFILE => Some((p as usize, AxonIdx(self.row_local[row]))),
            _ => None,
        }
    }

    /// The tag of flat synapse `flat`, if a profile with tags owns it.
    pub fn tag_of(&self, flat: usize) -> Option<i16> {
        self.tables.iter().find_map(|t| {
            if t.tag.is_empty() {
                return None;
            }
            let k = t.layout.flat.binary_search(&(flat as u32)).ok()?;
            t.tag.get(k).copied()
        })
    }

    /// Ends the step for every engine: learning phases where epochs end, then the clocks
    /// advance. Returns the synapse updates applied.
    #[inline(never)] // its own symbol in profiles: the learning engine's share of a step
    pub fn end_step(
        &mut self,
        syn_weight: &mut [i16],
        syn_delay: &mut [u8],
        delay_limit: u8,
        prng: &mut CorePrng,
    ) -> Result<u64, LearningError> {
        // The engines own the generator for the step (their hot loops run on a stack copy of
        // it); the same words in the same order, and the core's state advances by exactly those.
        let mut carry = PrngCarry(prng.clone());
        let result = self.end_step_with(syn_weight, syn_delay, delay_limit, &mut carry);
        *prng = carry.0;
        result
    }

    fn end_step_with(
        &mut self,
        syn_weight: &mut [i16],
        syn_delay: &mut [u8],
        delay_limit: u8,
        carry: &mut PrngCarry,
    ) -> Result<u64, LearningError> {
        let mut updates = 0;
        for t in &mut self.tables {
            let learns = t.engine.epoch_ends() || t.engine.seen().is_some();
            let n = t.layout.flat.len();
            let synaptic_delay = t.uses_delay && t.delay_is_synaptic;
            match t.contiguous {
                Some(start) if learns => {
                    let weight = &mut syn_weight[start..start + n];
                    let delay: &mut [u8] =
                        if synaptic_delay { &mut syn_delay[start..start + n] } else { &mut t.delay };
                    let mut view = PlasticSynapses {
                        pre_axon: &t.layout.pre,
                        post_compartment: &t.layout.post,
                        weight_mant: weight,
                        delay,
                        tag: &mut t.tag,
                    };
                    t.engine.end_step_bound_prng(&mut view, carry)?;
                    if synaptic_delay {
                        syn_delay[start..start + n].iter_mut().for_each(|d| *d = (*d).min(delay_limit));
                    }
                }
                None if learns => {
                    for (k, &s) in t.layout.flat.iter().enumerate() {
                        t.weight[k] = syn_weight[s as usize];
                        if synaptic_delay {
                            t.delay[k] = syn_delay[s as usize];
                        }
                    }
                    let mut view = PlasticSynapses {
                        pre_axon: &t.layout.pre,
                        post_compartment: &t.layout.post,
                        weight_mant: &mut t.weight,
                        delay: &mut t.delay,
                        tag: &mut t.tag,
                    };
                    t.engine.end_step_bound_prng(&mut view, carry)?;
                    for (k, &s) in t.layout.flat.iter().enumerate() {
                        syn_weight[s as usize] = t.weight[k];
                        if synaptic_delay {
                            syn_delay[s as usize] = t.delay[k].min(delay_limit);
                        }
                    }
                }
                // No epoch ends: only the clock advances, and no synapse is read.
                _ => t.engine.advance_idle(),
            }
            updates += t.engine.last_updates();
        }
        Ok(updates)
    }
}
