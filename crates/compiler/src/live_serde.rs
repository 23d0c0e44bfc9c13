//! The serde form of a running [`Live`] network and of the allocator's state, for training
//! checkpoints (docs/reliability.md, "Snapshot and resume").
//!
//! Hash maps are written as vectors of `(key, value)` pairs sorted by key, and hash sets as sorted
//! vectors: the same state always gives the same bytes, whatever the maps' hash seeds. The board
//! is written as its own snapshot payload (`chip::Board`'s serde form), so its restore runs every
//! check of `Board::restore`. Reading a `Live` back checks that the compiler's bookkeeping agrees
//! with itself and with the board (every index a later spawn, grow or read follows is in range),
//! so a damaged payload is an error rather than a panic later.

use std::borrow::Cow;
use std::collections::{HashMap, HashSet};
use std::hash::Hash;

use chip::{Board, BoardImage, BoardSpec, CoreAddress, CoreSlot};
use serde::de::Error as _;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::allocate::{AllocState, Allocator};
use crate::block::Block;
use crate::compile::{Compiled, CompiledInput, LearningSite, Placement, ResolvedCurrent, ResolvedProbe};
use crate::discretize::DiscretizeInfo;
use crate::lower::BlockOrigin;
use crate::network::Network;
use crate::spawn::Live;

/// `#[serde(with = "sorted_map")]`: a `HashMap` as a vector of `(key, value)` sorted by key.
pub(crate) mod sorted_map {
    use super::*;

    pub(crate) fn serialize<S: Serializer, K: Ord + Serialize, V: Serialize>(
        map: &HashMap<K, V>,
        serializer: S,
    ) -> Result<S::Ok, S::Error> {
        let mut pairs: Vec<(&K, &V)> = map.iter().collect();
        pairs.sort_unstable_by(|a, b| a.0.cmp(b.0));
        serializer.collect_seq(pairs)
    }

    pub(crate) fn deserialize<'de, D, K, V>(deserializer: D) -> Result<HashMap<K, V>, D::Error>
    where
        D: Deserializer<'de>,
        K: Deserialize<'de> + Eq + Hash + std::fmt::Debug,
        V: Deserialize<'de>,
    {
        let pairs: Vec<(K, V)> = Vec::deserialize(deserializer)?;
        let mut map = HashMap::with_capacity(pairs.len());
        for (k, v) in pairs {
            if map.contains_key(&k) {
                return Err(D::Error::custom(format!("the key {k:?} is listed twice")));
            }
            map.insert(k, v);
        }
        Ok(map)
    }
}

/// `#[serde(with = "sorted_set")]`: a `HashSet` as a sorted vector.
pub(crate) mod sorted_set {
    use super::*;

    pub(crate) fn serialize<S: Serializer, K: Ord + Serialize>(
        set: &HashSet<K>,
        serializer: S,
    ) -> Result<S::Ok, S::Error> {
        let mut keys: Vec<&K> = set.iter().collect();
        keys.sort_unstable();
        serializer.collect_seq(keys)
    }

    pub(crate) fn deserialize<'de, D, K>(deserializer: D) -> Result<HashSet<K>, D::Error>
    where
        D: Deserializer<'de>,
        K: Deserialize<'de> + Eq + Hash + std::fmt::Debug,
    {
        let keys: Vec<K> = Vec::deserialize(deserializer)?;
        let mut set = HashSet::with_capacity(keys.len());
        for k in keys {
            if !set.insert(k) {
                return Err(D::Error::custom("a key is listed twice"));
            }
        }
        Ok(set)
    }
}

/// A borrowed map written through [`sorted_map`].
struct Sorted<'a, K, V>(&'a HashMap<K, V>);

impl<K: Ord + Serialize, V: Serialize> Serialize for Sorted<'_, K, V> {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        sorted_map::serialize(self.0, serializer)
    }
}

/// An owned map read through [`sorted_map`].
struct Unsorted<K, V>(HashMap<K, V>);

impl<'de, K, V> Deserialize<'de> for Unsorted<K, V>
where
    K: Deserialize<'de> + Eq + Hash + std::fmt::Debug,
    V: Deserialize<'de>,
{
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        sorted_map::deserialize(deserializer).map(Unsorted)
    }
}

type BlockSynapse = (usize, usize);

/// Every field of [`Compiled`], including those its own `Serialize` (the `bmu compile` output)
/// leaves out.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct CompiledForm<'a> {
    network: Cow<'a, str>,
    dt: f64,
    seed: u64,
    spec: Cow<'a, BoardSpec>,
    allocator: Allocator,
    population_labels: Cow<'a, [String]>,
    blocks: Cow<'a, [Block]>,
    infos: Cow<'a, [Option<DiscretizeInfo>]>,
    origins: Cow<'a, [BlockOrigin]>,
    placements: Cow<'a, [Placement]>,
    image: Cow<'a, BoardImage>,
    alloc: Cow<'a, AllocState>,
    inputs: Cow<'a, [CompiledInput]>,
    probes: Cow<'a, [ResolvedProbe]>,
    currents: Cow<'a, [ResolvedCurrent]>,
    learning: Cow<'a, [LearningSite]>,
    warnings: Cow<'a, [String]>,
    #[serde(with = "sorted_map")]
    axon_bases: HashMap<BlockSynapse, u32>,
    #[serde(with = "sorted_map")]
    entry_bases: HashMap<BlockSynapse, u32>,
}

impl<'a> CompiledForm<'a> {
    fn of(c: &'a Compiled) -> Self {
        CompiledForm {
            network: Cow::Borrowed(&c.network),
            dt: c.dt,
            seed: c.seed,
            spec: Cow::Borrowed(&c.spec),
            allocator: c.allocator,
            population_labels: Cow::Borrowed(&c.population_labels),
            blocks: Cow::Borrowed(&c.blocks),
            infos: Cow::Borrowed(&c.infos),
            origins: Cow::Borrowed(&c.origins),
            placements: Cow::Borrowed(&c.placements),
            image: Cow::Borrowed(&c.image),
            alloc: Cow::Borrowed(&c.alloc),
            inputs: Cow::Borrowed(&c.inputs),
            probes: Cow::Borrowed(&c.probes),
            currents: Cow::Borrowed(&c.currents),
            learning: Cow::Borrowed(&c.learning),
            warnings: Cow::Borrowed(&c.warnings),
            // Small (one entry per block and synapse); copied so the field can use `with`.
            axon_bases: c.axon_bases.clone(),
            entry_bases: c.entry_bases.clone(),
        }
    }

    fn into_compiled(self) -> Compiled {
        Compiled {
            network: self.network.into_owned(),
            dt: self.dt,
            seed: self.seed,
            spec: self.spec.into_owned(),
            allocator: self.allocator,
            population_labels: self.population_labels.into_owned(),
            blocks: self.blocks.into_owned(),
            infos: self.infos.into_owned(),
            origins: self.origins.into_owned(),
            placements: self.placements.into_owned(),
            image: self.image.into_owned(),
            alloc: self.alloc.into_owned(),
            inputs: self.inputs.into_owned(),
            probes: self.probes.into_owned(),
            currents: self.currents.into_owned(),
            learning: self.learning.into_owned(),
            warnings: self.warnings.into_owned(),
            axon_bases: self.axon_bases,
            entry_bases: self.entry_bases,
        }
    }
}

#[derive(Serialize)]
struct LiveOut<'a> {
    board: &'a Board,
    compiled: CompiledForm<'a>,
    net: &'a Network,
    slots: Sorted<'a, CoreAddress, CoreSlot>,
    population_of: Sorted<'a, String, usize>,
    input_of: Sorted<'a, String, usize>,
    blocks_of: Sorted<'a, usize, Vec<usize>>,
    appended_entries: Sorted<'a, BlockSynapse, (usize, Vec<u32>)>,
    core_blocks: Sorted<'a, CoreAddress, Vec<(u32, usize)>>,
    reward_channel_of: Sorted<'a, (CoreAddress, String), u32>,
    pending_rewards: &'a [(CoreAddress, u32, String)],
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct LiveIn {
    board: Board,
    compiled: CompiledForm<'static>,
    net: Network,
    slots: Unsorted<CoreAddress, CoreSlot>,
    population_of: Unsorted<String, usize>,
    input_of: Unsorted<String, usize>,
    blocks_of: Unsorted<usize, Vec<usize>>,
    appended_entries: Unsorted<BlockSynapse, (usize, Vec<u32>)>,
    core_blocks: Unsorted<CoreAddress, Vec<(u32, usize)>>,
    reward_channel_of: Unsorted<(CoreAddress, String), u32>,
    pending_rewards: Vec<(CoreAddress, u32, String)>,
}

/// A running network serializes as its board's snapshot payload and the compiler's complete
/// bookkeeping; deserializing checks them against each other ([`check_live`]).
impl Serialize for Live {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        LiveOut {
            board: &self.board,
            compiled: CompiledForm::of(&self.compiled),
            net: &self.net,
            slots: Sorted(&self.slots),
            population_of: Sorted(&self.population_of),
            input_of: Sorted(&self.input_of),
            blocks_of: Sorted(&self.blocks_of),
            appended_entries: Sorted(&self.appended_entries),
            core_blocks: Sorted(&self.core_blocks),
            reward_channel_of: Sorted(&self.reward_channel_of),
            pending_rewards: &self.pending_rewards,
        }
        .serialize(serializer)
    }
}

impl<'de> Deserialize<'de> for Live {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let form = LiveIn::deserialize(deserializer)?;
        let live = Live {
            board: form.board,
            compiled: form.compiled.into_compiled(),
            net: form.net,
            slots: form.slots.0,
            population_of: form.population_of.0,
            input_of: form.input_of.0,
            blocks_of: form.blocks_of.0,
            appended_entries: form.appended_entries.0,
            core_blocks: form.core_blocks.0,
            reward_channel_of: form.reward_channel_of.0,
            pending_rewards: form.pending_rewards,
        };
        check_live(&live).map_err(|m| D::Error::custom(format!("inconsistent network state: {m}")))?;
        Ok(live)
    }
}

/// The consistency a running network keeps between its parts, as far as later calls index by it.
fn check_live(live: &Live) -> Result<(), String> {
    let c = &live.compiled;
    let n_blocks = c.blocks.len();
    if c.infos.len() != n_blocks || c.origins.len() != n_blocks || c.placements.len() != n_blocks {
        return Err(format!(
            "{n_blocks} blocks but {} discretizer records, {} origins and {} placements",
            c.infos.len(),
            c.origins.len(),
            c.placements.len()
        ));
    }
    if c.alloc.block_core.len() != n_blocks {
        return Err(format!("{n_blocks} blocks but {} allocator placements", c.alloc.block_core.len()));
    }
    if c.spec != *live.board.spec() {
        return Err("the compiler's chip config is not the board's".into());
    }
    if c.alloc.allocator != c.allocator {
        return Err("the allocator's strategy is not the compiled network's".into());
    }
    c.alloc.check(&c.spec)?;
    let n_populations = c.population_labels.len();
    if live.net.populations.len() != n_populations {
        return Err(format!(
            "{} populations in the network, {n_populations} in the compiled network",
            live.net.populations.len()
        ));
    }
    for (bi, ((o, p), &ci)) in c.origins.iter().zip(&c.placements).zip(&c.alloc.block_core).enumerate() {
        if o.population >= n_populations || o.start > o.stop {
            return Err(format!("block {bi}: origin {o:?} is outside the network"));
        }
        let account = c.alloc.cores.get(ci).ok_or_else(|| format!("block {bi}: no allocator core {ci}"))?;
        if account.address != p.core {
            return Err(format!("block {bi}: placed on {} but accounted on {}", p.core, account.address));
        }
        let slot = live.slot(p.core).ok_or_else(|| format!("block {bi}: {} has no board slot", p.core))?;
        let image = live.board.core_image(slot).ok_or_else(|| format!("block {bi}: no core {slot}"))?;
        let end = u64::from(p.compartment_offset) + c.blocks[bi].n_compartments() as u64;
        if end > image.compartments.len() as u64 {
            return Err(format!(
                "block {bi}: compartments up to {end} on a core of {}",
                image.compartments.len()
            ));
        }
    }
    for (&address, &slot) in &live.slots {
        if live.board.slot(address) != Some(slot) {
            return Err(format!("{address} is slot {slot} here but not on the board"));
        }
    }
    for acct in &c.alloc.cores {
        if acct.blocks.iter().any(|&b| b >= n_blocks) {
            return Err(format!("{} accounts for a block that does not exist", acct.address));
        }
    }
    for (label, &p) in &live.population_of {
        if live.net.populations.get(p).map(|x| &x.label) != Some(label) {
            return Err(format!("population '{label}' is not population {p}"));
        }
    }
    for (label, &i) in &live.input_of {
        if c.inputs.get(i).map(|x| &x.label) != Some(label) {
            return Err(format!("input '{label}' is not input {i}"));
        }
    }
    let n_sources = live.board.host_sources().len();
    for input in &c.inputs {
        if input.sources.iter().any(|&s| s as usize >= n_sources) {
            return Err(format!("input '{}' names a host source the board lacks", input.label));
        }
    }
    for (&p, blocks) in &live.blocks_of {
        if p >= n_populations || blocks.iter().any(|&b| b >= n_blocks || c.origins[b].population != p) {
            return Err(format!("the blocks of population {p} are not its blocks"));
        }
    }
    for (address, blocks) in &live.core_blocks {
        if live.slot(*address).is_none() || blocks.iter().any(|&(_, b)| b >= n_blocks) {
            return Err(format!("the blocks on {address} are not on the board"));
        }
        if blocks.windows(2).any(|w| w[0] > w[1]) {
            return Err(format!("the blocks on {address} are out of order"));
        }
    }
    for (map, what) in [(&c.axon_bases, "axon"), (&c.entry_bases, "synapse entry")] {
        for &(b, s) in map.keys() {
            if b >= n_blocks || s >= c.blocks[b].synapses.len() {
                return Err(format!("the {what} base of block {b} synapse {s} names neither"));
            }
        }
    }
    for &(b, s) in live.appended_entries.keys() {
        if b >= n_blocks || s >= c.blocks[b].synapses.len() {
            return Err(format!("appended entries of block {b} synapse {s}, which does not exist"));
        }
    }
    for (address, _) in live.reward_channel_of.keys() {
        if live.slot(*address).is_none() {
            return Err(format!("a reward channel on {address}, which is not on the board"));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sorted_map_writes_in_key_order_and_refuses_duplicates() {
        let map: HashMap<(usize, usize), u32> = [((2, 0), 5), ((0, 1), 7), ((0, 0), 9)].into_iter().collect();
        let text = ron::to_string(&Sorted(&map)).unwrap();
        assert_eq!(text, ron::to_string(&vec![((0, 0), 9), ((0, 1), 7), ((2, 0), 5)]).unwrap());
        let back: Unsorted<(usize, usize), u32> = ron::from_str(&text).unwrap();
        assert_eq!(back.0, map);
        assert!(ron::from_str::<Unsorted<(usize, usize), u32>>("[((0,0),1),((0,0),2)]").is_err());
    }

    use crate::compile::{compile, Options};
    use crate::network::{Connection, Input, InputKind, Lif, Neuron, Population, Weights};
    use crate::spawn::Growth;

    /// The learning example on two chips of small cores under `pack`, stepped, grown (spawned
    /// ensembles wired to old populations, a population grown in place) and stepped again.
    fn busy_live() -> Live {
        let path = format!("{}/../../examples/networks/reward_learning.ron", env!("CARGO_MANIFEST_DIR"));
        let net = Network::from_ron(&std::fs::read_to_string(&path).unwrap(), &path).unwrap();
        let mut spec = BoardSpec::loihi1();
        spec.n_chips = 2;
        spec.chip.core.max_compartments = 8;
        let compiled =
            compile(&net, &spec, &Options { allocator: Allocator::Pack, ..Options::default() }).unwrap();
        let options = chip::BoardOptions { master_seed: net.seed, ..chip::BoardOptions::default() };
        let mut live = Live::start(compiled, &net, options).unwrap();
        for _ in 0..20 {
            live.step(&[]).unwrap();
        }
        for i in 0..3 {
            let (ens, input) = (format!("ens{i}"), format!("in{i}"));
            let connect = |pre: &str, post: &str, weights| Connection {
                label: None,
                pre: pre.into(),
                post: post.into(),
                weights,
                tau_s: Some(0.005),
                delay: 1,
                learning_rule: None,
                reinforcement: None,
                weight_exp: None,
            };
            live.spawn(&Growth {
                populations: vec![Population {
                    label: ens.clone(),
                    n_neurons: 3,
                    neuron: Neuron::Lif(Lif::default()),
                }],
                inputs: vec![Input { label: input.clone(), n_outputs: 1, kind: InputKind::Host }],
                connections: vec![
                    connect(&input, &ens, Weights::All(4.0)),
                    connect("pre", &ens, Weights::All(1.5)),
                ],
                probes: vec![],
            })
            .unwrap();
            live.step(&[]).unwrap();
        }
        // Grow in place whichever population still has room on its core (a refused growth
        // changes nothing).
        let grown = ["post", "ens0", "ens1", "ens2", "reward"].iter().any(|p| live.grow(p, 1).is_ok());
        assert!(grown, "no population could grow in place");
        for _ in 0..15 {
            live.step(&[]).unwrap();
        }
        live
    }

    fn step_trace(live: &mut Live, steps: usize) -> Vec<(u64, Vec<(usize, usize)>)> {
        (0..steps)
            .map(|t| {
                let input = live.input_index(&format!("in{}", t % 3)).unwrap();
                let spikes = live.step(&[(input, 0)]).unwrap();
                (live.board.state_hash(), spikes.spikes)
            })
            .collect()
    }

    #[test]
    fn a_live_network_reads_back_to_the_same_bytes_and_runs_and_grows_on_identically() {
        let mut live = busy_live();
        assert!(live.board.n_cores() >= 3, "{} cores: the test wants several", live.board.n_cores());
        let text = ron::to_string(&live).unwrap();
        let mut back: Live = ron::from_str(&text).unwrap();
        assert_eq!(ron::to_string(&back).unwrap(), text);
        assert_eq!(step_trace(&mut live, 30), step_trace(&mut back, 30));
        // The allocator carries on where it was: a further spawn lands in the same place.
        let grow = |l: &mut Live| {
            l.spawn(&Growth {
                populations: vec![Population {
                    label: "late".into(),
                    n_neurons: 5,
                    neuron: Neuron::Lif(Lif::default()),
                }],
                ..Growth::default()
            })
            .unwrap()
        };
        assert_eq!(grow(&mut live), grow(&mut back));
        assert_eq!(live.image(), back.image());
        assert_eq!(step_trace(&mut live, 10), step_trace(&mut back, 10));
        assert_eq!(ron::to_string(&live).unwrap(), ron::to_string(&back).unwrap());
    }

    /// A named edit of a saved state.
    type Edit = (&'static str, fn(&mut Live));

    #[test]
    fn inconsistent_network_state_is_refused() {
        let live = busy_live();
        let edits: Vec<Edit> = vec![
            ("a placement missing", |l| {
                let _ = l.compiled.placements.pop();
            }),
            ("a wrong slot", |l| {
                let a = *l.slots.keys().min().unwrap();
                l.slots.insert(a, CoreSlot(999));
            }),
            ("a block that does not exist", |l| {
                let _ = l.blocks_of.insert(0, vec![999]);
            }),
            ("a label of another population", |l| {
                let _ = l.population_of.insert("pre".into(), 1);
            }),
            ("an input that does not exist", |l| {
                let _ = l.input_of.insert("in0".into(), 99);
            }),
            ("an entry base of no block", |l| {
                let _ = l.compiled.entry_bases.insert((999, 0), 0);
            }),
            ("an unaccounted core in use", |l| {
                let _ = l.compiled.alloc.cores.pop();
            }),
            ("a placement on another core", |l| {
                let other = l.compiled.placements.last().unwrap().core;
                l.compiled.placements[0].core =
                    if l.compiled.placements[0].core == other { CoreAddress::new(1, 100) } else { other };
            }),
        ];
        for (what, edit) in edits {
            let text = ron::to_string(&live).unwrap();
            let mut copy: Live = ron::from_str(&text).unwrap();
            edit(&mut copy);
            let edited = ron::to_string(&copy).unwrap();
            assert!(ron::from_str::<Live>(&edited).is_err(), "{what}: accepted");
        }
    }
}
