//! Every random draw of a run comes from the scene's `seed` through one of these named
//! streams, each its own generator (ChaCha8), so that adding a draw to one stream never
//! changes another's.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// What a stream draws.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stream {
    /// Robot `i`'s own object model: uniform ±`team.object_model_error` on the mass and each
    /// principal inertia (Section 5: 3 %).
    ObjectModel(usize),
    /// Robot `i`'s own robot model, the adaptive law's initial estimate: uniform
    /// ±`gains.robot_model_error` on each link's inertial parameters (Section 5: 5 %).
    RobotModel(usize),
    /// The leader's prior on π_h: the true π_h(0) plus N(0, σ|π_h,i|),
    /// σ = `human.initial_estimate_error` (Section 5: 0.3).
    HumanPrior,
    /// The channel's losses (`graph.loss_probability`), per (message, receiver): counter-based,
    /// see [`message_lost`].
    MessageLoss,
    /// `comanip matrix`'s random graphs of `n` robots (`matrix::random_edges`).
    Graph(usize),
}

impl Stream {
    /// The stream's salt, XOR'ed with the scene's seed.
    fn salt(self) -> u64 {
        match self {
            Stream::ObjectModel(i) => 0x000B_1EC7 + i as u64,
            Stream::RobotModel(i) => 0x00AD_A97E + i as u64,
            Stream::HumanPrior => 0x5EED_0F1C,
            Stream::MessageLoss => 0xB05_B05,
            Stream::Graph(n) => 0x06A9_0000 + n as u64,
        }
    }

    /// The stream's generator for a scene's `seed`.
    pub fn rng(self, seed: u64) -> ChaCha8Rng {
        ChaCha8Rng::seed_from_u64(seed ^ self.salt())
    }
}

/// Whether the message robot `from` sends at `sent_tick` is lost on its way to robot `to`
/// (probability `p`). The draw depends on those three numbers and the seed only — ChaCha8 of
/// [`Stream::MessageLoss`] at stream `from·2³² + to`, word `2·sent_tick` — so that the
/// in-process bus and an agent in its own process decide every loss alike, in any order.
pub fn message_lost(seed: u64, from: usize, to: usize, sent_tick: u64, p: f64) -> bool {
    use rand::Rng;
    if p <= 0.0 {
        return false;
    }
    let mut rng = Stream::MessageLoss.rng(seed);
    rng.set_stream(((from as u64) << 32) | to as u64);
    rng.set_word_pos(2 * sent_tick as u128);
    rng.random::<f64>() < p
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    /// Distinct streams give distinct draws; the same stream and seed, the same draws.
    #[test]
    fn streams_are_distinct_and_repeatable() {
        let all = [
            Stream::ObjectModel(0),
            Stream::ObjectModel(1),
            Stream::RobotModel(0),
            Stream::RobotModel(1),
            Stream::HumanPrior,
            Stream::MessageLoss,
            Stream::Graph(5),
        ];
        let first: Vec<u64> = all.iter().map(|s| s.rng(1).random()).collect();
        for (a, x) in first.iter().enumerate() {
            for y in &first[a + 1..] {
                assert_ne!(x, y);
            }
        }
        assert_eq!(
            Stream::HumanPrior.rng(7).random::<u64>(),
            Stream::HumanPrior.rng(7).random::<u64>()
        );
    }

    /// The loss draw is a function of (seed, from, to, tick): the same in any order, and its
    /// frequency is the probability (10 000 draws per pair, 4σ ≈ 2 % at p = 0.3).
    #[test]
    fn message_loss_is_counter_based_at_its_probability() {
        let p = 0.3;
        let forward: Vec<bool> = (0..10_000).map(|k| message_lost(5, 1, 2, k, p)).collect();
        let backward: Vec<bool> = (0..10_000)
            .rev()
            .map(|k| message_lost(5, 1, 2, k, p))
            .collect();
        assert!(forward.iter().eq(backward.iter().rev()));
        for (from, to) in [(1, 2), (2, 1), (0, 3)] {
            let lost = (0..10_000)
                .filter(|&k| message_lost(5, from, to, k, p))
                .count();
            let f = lost as f64 / 1e4;
            println!("{from} → {to}: {f:.4} lost (p = {p})");
            assert!((f - p).abs() < 0.02);
        }
        let a: Vec<bool> = (0..64).map(|k| message_lost(5, 1, 2, k, 0.5)).collect();
        let b: Vec<bool> = (0..64).map(|k| message_lost(5, 2, 1, k, 0.5)).collect();
        assert_ne!(a, b, "each direction its own stream");
        assert!(!(0..100).any(|k| message_lost(5, 1, 2, k, 0.0)));
    }
}
