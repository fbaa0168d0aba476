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
    /// The channel's losses (`graph.loss_probability`), per (message, receiver).
    MessageLoss,
}

impl Stream {
    /// The stream's salt, XOR'ed with the scene's seed.
    fn salt(self) -> u64 {
        match self {
            Stream::ObjectModel(i) => 0x000B_1EC7 + i as u64,
            Stream::RobotModel(i) => 0x00AD_A97E + i as u64,
            Stream::HumanPrior => 0x5EED_0F1C,
            Stream::MessageLoss => 0xB05_B05,
        }
    }

    /// The stream's generator for a scene's `seed`.
    pub fn rng(self, seed: u64) -> ChaCha8Rng {
        ChaCha8Rng::seed_from_u64(seed ^ self.salt())
    }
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
}
