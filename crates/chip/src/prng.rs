//! The chip's pseudo-random generator: SplitMix64 (Steele, Lea and Flood, 2014), one stream per
//! core. It is written here rather than borrowed so that its bits are fixed forever, whatever
//! version of any RNG crate is in the tree.

/// One core's noise stream. The state advances by the golden-ratio increment and every output is
/// the SplitMix64 finaliser of the new state.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct CorePrng {
    state: u64,
}

const GOLDEN_GAMMA: u64 = 0x9E37_79B9_7F4A_7C15;

fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl CorePrng {
    /// The stream of the core with global index `core_index` (`chip * cores_per_chip + core`),
    /// under `master_seed`. Distinct cores get decorrelated streams because the seed is hashed
    /// together with the index rather than added to it.
    pub fn for_core(master_seed: u64, core_index: u64) -> Self {
        CorePrng { state: mix64(master_seed ^ mix64(core_index.wrapping_add(GOLDEN_GAMMA))) }
    }

    /// The next 64 uniform bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(GOLDEN_GAMMA);
        mix64(self.state)
    }

    /// A noise draw, uniform over the 255 integers `-127..=127` (multiply-shift on the top 32 bits;
    /// the bias of that mapping is below 2^-24).
    pub fn next_noise_draw(&mut self) -> i32 {
        let top = self.next_u64() >> 32;
        let span = (2 * crate::fixed::NOISE_DRAW_MAX + 1) as u64;
        ((top * span) >> 32) as i32 - crate::fixed::NOISE_DRAW_MAX
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_cover_the_range_and_nothing_else() {
        let mut rng = CorePrng::for_core(7, 3);
        let mut seen = [0u32; 255];
        for _ in 0..200_000 {
            let d = rng.next_noise_draw();
            assert!((-127..=127).contains(&d));
            seen[(d + 127) as usize] += 1;
        }
        assert!(seen.iter().all(|&n| n > 500), "every value is drawn");
    }

    #[test]
    fn streams_are_fixed_and_distinct() {
        let a: Vec<u64> = {
            let mut r = CorePrng::for_core(1, 0);
            (0..4).map(|_| r.next_u64()).collect()
        };
        let b: Vec<u64> = {
            let mut r = CorePrng::for_core(1, 1);
            (0..4).map(|_| r.next_u64()).collect()
        };
        assert_ne!(a, b);
        let again: Vec<u64> = {
            let mut r = CorePrng::for_core(1, 0);
            (0..4).map(|_| r.next_u64()).collect()
        };
        assert_eq!(a, again);
    }
}
