//! Piecewise-linear keyframe schedules, for the human's stiffness and damping.

use serde::{Deserialize, Serialize};

/// Keyframes `[[t_s, value], …]` with non-decreasing times; linear in between, constant
/// before the first and after the last.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Schedule(pub Vec<[f64; 2]>);

impl Schedule {
    pub fn constant(v: f64) -> Self {
        Schedule(vec![[0.0, v]])
    }

    /// Value at time `t` [s].
    pub fn at(&self, t: f64) -> f64 {
        let k = &self.0;
        match k.iter().position(|p| p[0] > t) {
            None => k.last().map_or(0.0, |p| p[1]),
            Some(0) => k[0][1],
            Some(i) => {
                let ([t0, v0], [t1, v1]) = (k[i - 1], k[i]);
                v0 + (v1 - v0) * (t - t0) / (t1 - t0)
            }
        }
    }

    /// Why this schedule is not usable, if it is not.
    pub fn problem(&self) -> Option<String> {
        if self.0.is_empty() {
            return Some("expected at least one keyframe [t_s, value]".into());
        }
        for w in self.0.windows(2) {
            if w[1][0] < w[0][0] {
                return Some(format!(
                    "keyframe times must not decrease (found {} after {})",
                    w[1][0], w[0][0]
                ));
            }
        }
        self.0
            .iter()
            .find(|p| !p[0].is_finite() || !p[1].is_finite() || p[1] < 0.0)
            .map(|p| {
                format!(
                    "expected finite times and values ≥ 0, found [{}, {}]",
                    p[0], p[1]
                )
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolates_and_holds_the_ends() {
        let s = Schedule(vec![[2.0, 10.0], [3.0, 30.0], [8.0, 30.0], [9.0, 10.0]]);
        for (t, want) in [
            (0.0, 10.0),
            (2.5, 20.0),
            (5.0, 30.0),
            (8.75, 15.0),
            (20.0, 10.0),
        ] {
            println!("t = {t}: {} (expected {want})", s.at(t));
            assert!((s.at(t) - want).abs() < 1e-12);
        }
    }

    #[test]
    fn a_step_is_two_keyframes_at_the_same_time() {
        let s = Schedule(vec![[1.0, 0.0], [1.0, 5.0]]);
        assert_eq!(s.at(0.999), 0.0);
        assert_eq!(s.at(1.0), 5.0);
        assert!(s.problem().is_none());
        assert!(Schedule(vec![[1.0, 0.0], [0.5, 1.0]]).problem().is_some());
    }
}
