//! Shared by the chip crate's integration tests: a random multi-chip board and a scalar reference
//! model written from FORMAT.md independently of the crate's fast step.

#![allow(dead_code)]

use std::collections::BTreeMap;

use chip::*;

pub struct Lcg(pub u64);
impl Lcg {
    pub fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        self.0 >> 33
    }
    pub fn below(&mut self, n: u64) -> u64 {
        self.next() % n.max(1)
    }
    pub fn range(&mut self, lo: i64, hi: i64) -> i64 {
        lo + self.below((hi - lo + 1) as u64) as i64
    }
}

/// A board of `n_cores` cores spread over 2 chips, with cross-chip output axons, population axons
/// (bases, unused axons, atoms), delays, noise on some cores and host sources.
pub fn random_board(seed: u64, n_cores: usize, n_cx: usize, delays: bool) -> (BoardSpec, BoardImage) {
    let mut rng = Lcg(seed);
    let mut spec = BoardSpec::loihi1();
    spec.n_chips = 2;
    let addr = |c: usize| CoreAddress::new((c % 2) as u32, (c / 2) as u32);
    let mut cores = Vec::new();
    for c in 0..n_cores {
        let mut core = CoreImage::new(addr(c));
        core.vmin = -(1 << 23) + 1;
        core.vmax = (1 << 23) - 1;
        if c % 3 == 1 {
            core.noise = CoreNoise {
                exp: rng.range(3, 12) as i8,
                mant_offset: rng.range(-2, 2) as i32,
                at_membrane: c % 2 == 0,
            };
        }
        let vths = [40u32, 100, 300];
        for i in 0..n_cx {
            core.push_compartment(CompartmentParams {
                decay_u: [0u16, 400, 1023, 4095][i % 4],
                decay_v: [0u16, 256, 2000][i % 3],
                vth_mant: vths[i % 3],
                bias_mant: if i % 5 == 0 { rng.range(-50, 400) as i32 } else { 0 },
                bias_exp: (i % 3) as u8,
                refract_delay: [1u8, 2, 3][i % 3],
                noise_enabled: i % 2 == 0,
            });
        }
        core.synapse_groups.push(SynapseGroup { weight_exp: 0, ..Default::default() });
        core.synapse_groups.push(SynapseGroup { weight_exp: 3, delay_bits: 6, ..Default::default() });
        // Entry 0: discrete rows; entry 1: 3 atoms shared by population axons.
        for e in 0..n_cx / 2 {
            let n_t = rng.range(1, 6) as usize;
            let mut row = SynapseRow::default();
            for _ in 0..n_t {
                row.targets.push(rng.below(n_cx as u64) as u16);
                row.weight_mant.push(rng.range(-256, 255) as i16);
                if delays {
                    row.delays.push(rng.range(0, 5) as u8);
                }
            }
            core.synapse_entries
                .push(SynapseEntry { group: SynapseGroupIdx((e % 2) as u32), rows: vec![row] });
            core.input_axons.push(InputAxon { entry: SynapseEntryIdx(e as u32), compartment_base: 0 });
        }
        let pop = core.synapse_entries.len() as u32;
        let mut rows = Vec::new();
        for _ in 0..3 {
            rows.push(SynapseRow {
                targets: vec![0, 1, 2, 3],
                weight_mant: (0..4).map(|_| rng.range(-100, 255) as i16).collect(),
                delays: Vec::new(),
            });
        }
        core.synapse_entries.push(SynapseEntry { group: SynapseGroupIdx(1), rows });
        for base in [0, 4, -1, (n_cx - 4) as i32] {
            core.input_axons.push(InputAxon { entry: SynapseEntryIdx(pop), compartment_base: base });
        }
        cores.push(core);
    }
    // Output axons: to random cores (any chip).
    let n_axons: Vec<usize> = cores.iter().map(|c| c.input_axons.len()).collect();
    let n_discrete = n_cx / 2;
    for core in cores.iter_mut() {
        for i in 0..n_cx {
            if rng.below(3) == 0 {
                continue;
            }
            let d = rng.below(n_cores as u64) as usize;
            let axon = rng.below(n_axons[d] as u64) as usize;
            let atom = if axon >= n_discrete { rng.below(3) as u16 } else { 0 };
            core.output_axons[i].push(AxonTarget { core: addr(d), axon: AxonIdx(axon as u32), atom });
        }
    }
    let mut host_sources = Vec::new();
    for _ in 0..8 {
        let d = rng.below(n_cores as u64) as usize;
        host_sources.push(HostSource {
            destinations: vec![AxonTarget {
                core: addr(d),
                axon: AxonIdx(rng.below(n_discrete as u64) as u32),
                atom: 0,
            }],
        });
    }
    (spec, BoardImage { cores, host_sources })
}

/// Host inputs for step `t` of a random run.
pub fn random_inputs(seed: u64, t: u64, n_sources: usize, n_cores: usize, n_cx: usize) -> HostInputs {
    let mut rng = Lcg(seed ^ t.wrapping_mul(0x9E3779B97F4A7C15));
    let mut hi = HostInputs::default();
    for s in 0..n_sources {
        if rng.below(3) == 0 {
            hi.source_spikes.push(HostSourceIdx(s as u32));
        }
    }
    for _ in 0..2 {
        hi.currents.push(CurrentInjection {
            core: CoreSlot(rng.below(n_cores as u64) as u32),
            compartment: CompartmentIdx(rng.below(n_cx as u64) as u32),
            current: rng.range(-3000, 30000) as i32,
        });
    }
    hi
}

// ---- The scalar reference model ------------------------------------------------------------------

fn ref_wrap(x: i64, bits: u32) -> i64 {
    let m = 1i64 << (bits + 1);
    let h = 1i64 << bits;
    (x + h).rem_euclid(m) - h
}

fn ref_dec(x: i64, r: i64) -> i64 {
    let s = x.signum();
    s * ((x.abs() * r) / 4096)
}

pub struct Reference {
    pub image: BoardImage,
    pub seed: u64,
    pub cores_per_chip: u64,
    pub u: Vec<Vec<i64>>,
    pub v: Vec<Vec<i64>>,
    pub refr: Vec<Vec<i64>>,
    pub rng: Vec<CorePrng>,
    /// (step, core, compartment) -> pending synaptic input
    pub pending: BTreeMap<(u64, usize, usize), i64>,
    /// spikes routed for the next step: (core, axon, atom)
    pub routed: Vec<(usize, usize, usize)>,
    pub spiked: Vec<Vec<usize>>,
    /// Overflows of the last step, summed over cores: q, u, u2.
    pub overflows: [u64; 3],
    pub t: u64,
}

impl Reference {
    pub fn new(image: BoardImage, seed: u64, cores_per_chip: u64) -> Self {
        let n = image.cores.len();
        let rng = image
            .cores
            .iter()
            .map(|c| {
                CorePrng::for_core(seed, c.address.chip.0 as u64 * cores_per_chip + c.address.core.0 as u64)
            })
            .collect();
        let u = image.cores.iter().map(|c| vec![0; c.compartments.len()]).collect::<Vec<_>>();
        Reference {
            v: u.clone(),
            refr: u.clone(),
            u,
            image,
            seed,
            cores_per_chip,
            rng,
            pending: BTreeMap::new(),
            routed: Vec::new(),
            spiked: vec![Vec::new(); n],
            overflows: [0; 3],
            t: 0,
        }
    }

    fn slot(&self, a: CoreAddress) -> usize {
        self.image.cores.iter().position(|c| c.address == a).unwrap()
    }

    /// One step with same-step host inputs.
    pub fn step(&mut self, hi: &HostInputs) {
        self.t += 1;
        let t = self.t;
        let mut arriving = std::mem::take(&mut self.routed);
        for s in &hi.source_spikes {
            for d in self.image.host_sources[s.index()].destinations.clone() {
                arriving.push((self.slot(d.core), d.axon.index(), d.atom as usize));
            }
        }
        for s in &hi.axon_spikes {
            arriving.push((s.core.index(), s.axon.index(), s.atom as usize));
        }
        for (c, a, atom) in arriving {
            let core = &self.image.cores[c];
            let axon = core.input_axons[a];
            if axon.compartment_base < 0 {
                continue;
            }
            let entry = &core.synapse_entries[axon.entry.index()];
            let exp = core.synapse_groups[entry.group.index()].weight_exp as i64;
            let row = &entry.rows[atom];
            for k in 0..row.targets.len() {
                let d = if row.delays.is_empty() { 0 } else { row.delays[k] as u64 };
                let cx = axon.compartment_base as usize + row.targets[k] as usize;
                *self.pending.entry((t + d, c, cx)).or_insert(0) +=
                    row.weight_mant[k] as i64 * (1i64 << (6 + exp));
            }
        }
        for cur in &hi.currents {
            *self.pending.entry((t, cur.core.index(), cur.compartment.index())).or_insert(0) +=
                cur.current as i64;
        }
        self.overflows = [0; 3];
        for c in 0..self.image.cores.len() {
            self.spiked[c].clear();
            let core = self.image.cores[c].clone();
            for i in 0..core.compartments.len() {
                let p = core.compartments.get(i).unwrap();
                let noise = if p.noise_enabled && core.compartments.noise_enabled.iter().any(|&e| e) {
                    let draw = self.rng[c].next_noise_draw() as f64;
                    ((draw + 64.0 * core.noise.mant_offset as f64) * 2f64.powi(core.noise.exp as i32 - 7))
                        .trunc() as i64
                } else {
                    0
                };
                let mut q = self.pending.remove(&(t, c, i)).unwrap_or(0);
                if !core.noise.at_membrane {
                    q += noise;
                }
                let q_wrapped = ref_wrap(q, 21);
                self.overflows[0] += (q_wrapped != q) as u64;
                let u_sum = ref_dec(self.u[c][i], 4095 - p.decay_u as i64) + q_wrapped;
                let u = ref_wrap(u_sum, 23);
                self.overflows[1] += (u != u_sum) as u64;
                let mut u2_sum = u + p.bias_mant as i64 * (1 << p.bias_exp);
                if core.noise.at_membrane {
                    u2_sum += noise;
                }
                let u2 = ref_wrap(u2_sum, 23);
                self.overflows[2] += (u2 != u2_sum) as u64;
                let mut v = ref_wrap(ref_dec(self.v[c][i], 4096 - p.decay_v as i64) + u2, 31);
                v = v.clamp(core.vmin as i64, core.vmax as i64);
                if self.refr[c][i] > 0 {
                    v = 0;
                }
                let spiked = v > (p.vth_mant as i64) << 6;
                if spiked {
                    v = 0;
                    self.refr[c][i] = p.refract_delay as i64;
                    self.spiked[c].push(i);
                    for d in &core.output_axons[i] {
                        let s = self.slot(d.core);
                        self.routed.push((s, d.axon.index(), d.atom as usize));
                    }
                }
                self.refr[c][i] = (self.refr[c][i] - 1).max(0);
                self.u[c][i] = u;
                self.v[c][i] = v;
            }
        }
    }
}
