//! The single-block chip BMU ("Loihi" variant): seed 0, 500 episodes, every environment step
//! running K real chip steps (K = 2 in host mode, 3 on chip; one more read on self-loops). K is in
//! each bench's name. Target: under 2 s per seed. Prints one `RESULT` line per mode with chip
//! timesteps per second.

use std::time::{Duration, Instant};

use agents::{BmuChipSingleAgent, BmuChipSingleOptions, BmuUpdateMode};
use chip::BoardSpec;
use criterion::{criterion_group, criterion_main, Criterion};
use gym::{run_episodes, CartPole, RunOptions};

/// (environment steps, chip steps, learning-engine updates)
fn train_seed0(options: &BmuChipSingleOptions) -> (u64, u64, u64) {
    let mut env = CartPole::new(500);
    let mut agent = BmuChipSingleAgent::new(options.clone(), &BoardSpec::loihi1(), 0).expect("defaults");
    let out =
        run_episodes(&mut env, &mut agent, &RunOptions { episodes: 500, seed: 0, ..RunOptions::default() });
    assert!(out.error.is_none());
    let counts = agent.episode_counts();
    (
        out.total_steps() as u64,
        counts.iter().map(|c| c.chip_steps).sum(),
        counts.iter().map(|c| c.learning_updates).sum(),
    )
}

fn bench(c: &mut Criterion) {
    for (mode, update) in [("host", BmuUpdateMode::Host), ("on_chip", BmuUpdateMode::OnChip)] {
        let options = BmuChipSingleOptions { update, ..BmuChipSingleOptions::default() };
        let k = BmuChipSingleAgent::new(options.clone(), &BoardSpec::loihi1(), 0)
            .expect("defaults")
            .chip_steps_per_env_step();
        let (env_steps, chip_steps, updates) = train_seed0(&options);
        c.bench_function(&format!("bmu_single_{mode}_K{k}_seed0_500_episodes"), |b| {
            b.iter(|| train_seed0(&options))
        });

        let mut best = Duration::MAX;
        for _ in 0..3 {
            let t = Instant::now();
            std::hint::black_box(train_seed0(&options));
            best = best.min(t.elapsed());
        }
        let seconds = best.as_secs_f64();
        println!(
            "RESULT tool=bmu bench=bmu_single update={mode} k={k} seed=0 episodes=500 env_steps={env_steps} chip_steps={chip_steps} learning_updates={updates} best_s={seconds:.3} chip_steps_per_s={:.0}",
            chip_steps as f64 / seconds
        );
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10).measurement_time(Duration::from_secs(10));
    targets = bench
}
criterion_main!(benches);
