//! Motor babbling noise: ε ~ N(0, σ_b² I) over the N·C gait entries, drawn in the order n·C + c,
//! from ChaCha8 seeded with the run seed (`seed_from_u64`) on stream = the increment, through
//! rand_distr's StandardNormal. The generator's position is plain data, so a checkpoint
//! restores it exactly.

use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// Where the noise generator stands: enough to recreate it bit for bit.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
pub struct RngState {
    /// The seed.
    pub seed: u64,
    /// The ChaCha stream (the increment).
    pub stream: u64,
    /// The position in the stream, in 32-bit words.
    pub word_pos: u128,
}

/// The babbling noise generator: ChaCha8 from the run's seed, one stream per increment.
#[derive(Clone, Debug)]
pub struct Babbler {
    seed: u64,
    rng: ChaCha8Rng,
}

impl Babbler {
    /// The generator of increment `increment` (its own stream) of a run seeded `seed`.
    pub fn new(seed: u64, increment: u32) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(u64::from(increment));
        Babbler { seed, rng }
    }

    /// Recreates a generator where [`Babbler::state`] left it.
    pub fn restore(state: RngState) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(state.seed);
        rng.set_stream(state.stream);
        rng.set_word_pos(state.word_pos);
        Babbler {
            seed: state.seed,
            rng,
        }
    }

    /// Where it stands.
    pub fn state(&self) -> RngState {
        RngState {
            seed: self.seed,
            stream: self.rng.get_stream(),
            word_pos: self.rng.get_word_pos(),
        }
    }

    /// Fills `eps` with σ_b · N(0, 1) draws, in index order.
    pub fn draw(&mut self, sigma: f64, eps: &mut [f64]) {
        for e in eps.iter_mut() {
            let z: f64 = StandardNormal.sample(&mut self.rng);
            *e = sigma * z;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn restored_generator_continues_the_same_draws() {
        let mut a = Babbler::new(9, 2);
        let mut eps = [0.0; 7];
        a.draw(0.2, &mut eps);
        let mut b = Babbler::restore(a.state());
        let (mut x, mut y) = ([0.0; 13], [0.0; 13]);
        a.draw(0.2, &mut x);
        b.draw(0.2, &mut y);
        assert_eq!(x, y);
    }
}
