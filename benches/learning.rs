//! Cost of the on-chip learning engine against bmu's own synaptic delivery, in one run.
//!
//! Workload (issue 4): pair STDP `dw = 2^-2*x1*y0 - 2^-2*y1*x0` on 64 input axons x 1024
//! compartments, every synapse plastic (65536), pre and post spike probability 0.05 per step,
//! `t_epoch` = 1, the Loihi-1 default profile. Post spikes are forced by a large host current
//! into a random 5% of the compartments, so both boards see the same spikes.
//!
//! Three measurements, each with criterion's throughput in elements:
//! * `delivery`: a board with the same synapses, none plastic; elements = synaptic events.
//! * `step_with_learning`: the same board with the synapses plastic; elements = synapse updates.
//! * `learning_epoch`: the difference of the two (what learning adds to a step), printed at the
//!   end as the ratio `learning time per update / delivery time per event` (target <= 3). Both
//!   sides are timed step by step on interleaved rounds, keeping each step's fastest round, so
//!   that another process taking the CPU inflates neither.
//!
//! `cargo bench --bench learning` (or `-- --quick`).

use criterion::{criterion_group, criterion_main, Criterion, Throughput};

use chip::learning::{LearningProfile, ProfileKind, SignMode, TraceParams, TraceSet, WeightFormat};
use chip::{
    AxonIdx, AxonSpike, Board, BoardImage, BoardOptions, BoardSpec, CompartmentIdx, CompartmentParams,
    CoreAddress, CoreImage, CoreSlot, CurrentInjection, HostInputs, InputAxon, SynapseEntry, SynapseEntryIdx,
    SynapseGroup, SynapseGroupIdx, SynapseRow,
};
use microcode::{parse_program, LearningLimits};

const AXONS: usize = 64;
const COMPARTMENTS: usize = 1024;
const P: f64 = 0.05;
const STEPS: usize = 256;
/// Threshold mantissa: the threshold is `VTH_MANT << 6` = 2^20.
const VTH_MANT: u32 = 1 << 14;
/// Above the threshold by far more than the synapses deliver in one step (at most a handful of
/// axons x |w| <= 100 x 2^6 ~ 2^15), and inside the 22-bit q accumulator (|q| < 2^21), so exactly
/// the chosen compartments spike.
const FORCE_CURRENT: i32 = (1 << 20) + (1 << 19);

struct SplitMix(u64);
impl SplitMix {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn image(plastic: bool) -> BoardImage {
    let mut core = CoreImage::new(CoreAddress::new(0, 0));
    let p = CompartmentParams { decay_u: 4095, decay_v: 4095, vth_mant: VTH_MANT, ..Default::default() };
    for _ in 0..COMPARTMENTS {
        core.push_compartment(p);
    }
    if plastic {
        let program =
            parse_program("dw = 2^-2*x1*y0 - 2^-2*y1*x0", &LearningLimits::default()).expect("rule is valid");
        let mut profile = LearningProfile::new(ProfileKind::Loihi1, program);
        profile.t_epoch = 1;
        profile.traces = TraceSet {
            x1: Some(TraceParams { impulse: 16.0, tau: 8 }),
            y1: Some(TraceParams { impulse: 16.0, tau: 8 }),
            ..Default::default()
        };
        profile.weight = WeightFormat { sign_mode: SignMode::Mixed, num_weight_bits: 8 };
        core.learning_profiles.push(profile);
    }
    core.synapse_groups.push(SynapseGroup {
        plastic,
        learning_profile: plastic.then_some(0),
        ..Default::default()
    });
    let mut rng = SplitMix(5);
    for a in 0..AXONS {
        let targets: Vec<u16> = (0..COMPARTMENTS as u16).collect();
        let weight_mant = targets.iter().map(|_| (rng.next() * 200.0) as i16 - 100).collect();
        core.synapse_entries.push(SynapseEntry {
            group: SynapseGroupIdx(0),
            rows: vec![SynapseRow { targets, weight_mant, delays: vec![] }],
        });
        core.input_axons.push(InputAxon { entry: SynapseEntryIdx(a as u32), compartment_base: 0 });
    }
    BoardImage { cores: vec![core], host_sources: vec![] }
}

fn inputs() -> Vec<HostInputs> {
    let mut rng = SplitMix(9);
    (0..STEPS)
        .map(|_| HostInputs {
            axon_spikes: (0..AXONS)
                .filter(|_| rng.next() < P)
                .map(|a| AxonSpike { core: CoreSlot(0), axon: AxonIdx(a as u32), atom: 0 })
                .collect(),
            currents: (0..COMPARTMENTS)
                .filter(|_| rng.next() < P)
                .map(|c| CurrentInjection {
                    core: CoreSlot(0),
                    compartment: CompartmentIdx(c as u32),
                    current: FORCE_CURRENT,
                })
                .collect(),
            ..Default::default()
        })
        .collect()
}

fn board(plastic: bool) -> Board {
    Board::new(&BoardSpec::loihi1(), image(plastic), BoardOptions::default()).expect("the bench core fits")
}

/// Seconds per step and (mean events, mean updates) per step over `rounds` passes of the inputs.
fn time_steps(board: &mut Board, inputs: &[HostInputs], rounds: usize) -> (f64, f64, f64) {
    let before = board.total_counters();
    let start = std::time::Instant::now();
    for _ in 0..rounds {
        for i in inputs {
            board.step(i).expect("bench inputs are valid");
        }
    }
    let seconds = start.elapsed().as_secs_f64();
    let after = board.total_counters();
    let n = (rounds * inputs.len()) as f64;
    (
        seconds / n,
        (after.synaptic_events - before.synaptic_events) as f64 / n,
        (after.learning_updates - before.learning_updates) as f64 / n,
    )
}

/// Times every step of `inputs` on its own, keeping in `best[i]` the fastest time of step `i` seen;
/// returns the total time of the pass.
fn time_each_step(board: &mut Board, inputs: &[HostInputs], best: &mut [f64]) -> f64 {
    let mut total = 0.0;
    for (i, input) in inputs.iter().enumerate() {
        let start = std::time::Instant::now();
        board.step(input).expect("bench inputs are valid");
        let t = start.elapsed().as_secs_f64();
        best[i] = best[i].min(t);
        total += t;
    }
    total
}

fn bench_learning(c: &mut Criterion) {
    let inputs = inputs();
    let mut group = c.benchmark_group("learning");
    group.sample_size(10);
    for (name, plastic) in [("delivery", false), ("step_with_learning", true)] {
        let mut b = board(plastic);
        let (_, events, updates) = time_steps(&mut b, &inputs, 1);
        let elements = if plastic { updates } else { events };
        group.throughput(Throughput::Elements(elements.max(1.0) as u64));
        group.bench_function(name, |bencher| {
            bencher.iter_custom(|iters| {
                let start = std::time::Instant::now();
                for i in 0..iters as usize {
                    b.step(&inputs[i % STEPS]).expect("bench inputs are valid");
                }
                start.elapsed()
            })
        });
    }
    group.finish();

    // The ratio, measured in this run on interleaved rounds so that the machine's load hits
    // both sides alike. Each step is timed on its own and the fastest of the rounds kept, so a
    // step that lost the CPU to another process (the machine is shared) does not count.
    // A baseline without axon spikes (same forced currents) isolates delivery from the
    // compartment update that every step pays.
    let no_axons: Vec<HostInputs> =
        inputs.iter().map(|i| HostInputs { axon_spikes: Vec::new(), ..i.clone() }).collect();
    let mut baseline = board(false);
    let mut without = board(false);
    let mut with = board(true);
    let (mut best_base, mut best_without, mut best_with) =
        (vec![f64::INFINITY; STEPS], vec![f64::INFINITY; STEPS], vec![f64::INFINITY; STEPS]);
    let (mut events, mut updates) = (0.0, 0.0);
    // Mean step times over all rounds (the estimate earlier versions of this bench printed).
    let (mut mean_base, mut mean_without, mut mean_with) = (0.0, 0.0, 0.0);
    const ROUNDS: usize = 15;
    let per_step = 1.0 / (ROUNDS * STEPS) as f64;
    for _ in 0..ROUNDS {
        mean_base += time_each_step(&mut baseline, &no_axons, &mut best_base) * per_step;
        let before = without.total_counters().synaptic_events;
        mean_without += time_each_step(&mut without, &inputs, &mut best_without) * per_step;
        events += (without.total_counters().synaptic_events - before) as f64 * per_step;
        let before = with.total_counters().learning_updates;
        mean_with += time_each_step(&mut with, &inputs, &mut best_with) * per_step;
        updates += (with.total_counters().learning_updates - before) as f64 * per_step;
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (t_base, t_without, t_with) = (mean(&best_base), mean(&best_without), mean(&best_with));
    let spikes_per_step = with.total_counters().spikes as f64 / (ROUNDS * STEPS) as f64;
    assert!(spikes_per_step > 0.0, "the forced compartments must spike (post spikes drive y0)");
    let ratio = |t_base: f64, t_without: f64, t_with: f64| {
        let learning = (t_with - t_without).max(0.0);
        let per_update = learning / updates.max(1.0);
        let delivery = (t_without - t_base).max(1e-12);
        let per_event = delivery / events.max(1.0);
        (delivery, per_event, learning, per_update, per_update / per_event)
    };
    let (delivery, per_event, learning, per_update, best_ratio) = ratio(t_base, t_without, t_with);
    // Under load the mean delivery difference can come out at or below zero: no ratio then.
    let mean_ratio = match ratio(mean_base, mean_without, mean_with) {
        (delivery, .., r) if delivery > 1e-9 => format!("{r:.2}"),
        _ => "undefined".to_string(),
    };
    eprintln!(
        "learning bench: {events:.0} synaptic events/step delivered in {:.1} us/step ({:.2} ns/event); \
         learning adds {:.1} us/step for {updates:.0} synapse updates ({:.2} ns/update); \
         learning epoch / delivery of the same number of events = {best_ratio:.2} (target <= 3; \
         {mean_ratio} from the mean step times); {spikes_per_step:.1} post spikes/step",
        delivery * 1e6,
        per_event * 1e9,
        learning * 1e6,
        per_update * 1e9,
    );
}

criterion_group!(benches, bench_learning);
criterion_main!(benches);
