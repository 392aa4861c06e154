//! Generalized advantage estimation, GAE(γ, λ) (Schulman et al. 2016), over the segments of
//! a batch, with truncation kept apart from termination.

/// How a transition ends its segment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepEnd {
    /// The episode goes on: the next row of the segment is the next state.
    Continues,
    /// The task ended: the next state has value 0 (no bootstrap).
    Terminated,
    /// The episode was cut (a time limit, or the end of the batch): the next state is real
    /// and its value `V(s')` is bootstrapped.
    Truncated,
}

/// GAE over one segment (consecutive transitions of one environment copy): with
/// `δₜ = rₜ + γ V(sₜ₊₁) − V(sₜ)` (`V(sₜ₊₁)` = 0 after a termination, `boot[t]` after a
/// truncation, `values[t + 1]` otherwise), `Âₜ = δₜ + γλ Âₜ₊₁` within an episode.
///
/// `boot[t]` is read only where `ends[t]` is [`StepEnd::Truncated`]. The last row of a
/// segment must not be [`StepEnd::Continues`] (the batch end is a truncation). Writes the
/// advantages into `adv`.
pub fn gae(
    rewards: &[f64],
    values: &[f64],
    boot: &[f64],
    ends: &[StepEnd],
    gamma: f64,
    lambda: f64,
    adv: &mut [f64],
) {
    let n = rewards.len();
    debug_assert!(n == 0 || ends[n - 1] != StepEnd::Continues);
    let mut next_adv = 0.0;
    for t in (0..n).rev() {
        let (next_v, carry) = match ends[t] {
            StepEnd::Continues => (values[t + 1], gamma * lambda * next_adv),
            StepEnd::Terminated => (0.0, 0.0),
            StepEnd::Truncated => (boot[t], 0.0),
        };
        let delta = rewards[t] + gamma * next_v - values[t];
        adv[t] = delta + carry;
        next_adv = adv[t];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A hand-computed case: two episodes in one segment, the first terminated, the second
    /// cut by a truncation, against `Âₜ = Σₖ (γλ)ᵏ δₜ₊ₖ` summed within each episode.
    #[test]
    fn gae_matches_a_hand_computed_case_and_tells_truncation_from_termination() {
        let (g, l) = (0.9, 0.8);
        let r = [1.0, 2.0, 0.5, -1.0, 3.0];
        let v = [0.5, 0.4, 0.3, 1.0, 2.0];
        let boot = [0.0, 0.0, 99.0, 0.0, 0.7];
        let ends = [
            StepEnd::Continues,
            StepEnd::Continues,
            StepEnd::Terminated,
            StepEnd::Continues,
            StepEnd::Truncated,
        ];
        let mut a = [0.0; 5];
        gae(&r, &v, &boot, &ends, g, l, &mut a);
        // episode 1 (terminated at t = 2: no bootstrap, boot[2] = 99 must not be read)
        let d0 = 1.0 + g * 0.4 - 0.5;
        let d1 = 2.0 + g * 0.3 - 0.4;
        let d2 = 0.5 - 0.3;
        // episode 2 (truncated at t = 4: bootstraps V(s') = 0.7)
        let d3 = -1.0 + g * 2.0 - 1.0;
        let d4 = 3.0 + g * 0.7 - 2.0;
        let gl = g * l;
        let want = [d0 + gl * d1 + gl * gl * d2, d1 + gl * d2, d2, d3 + gl * d4, d4];
        for (x, y) in a.iter().zip(&want) {
            assert!((x - y).abs() < 1e-14, "{a:?} vs {want:?}");
        }
        // termination instead of truncation at the end: no bootstrap, so Â₄ drops by γ·0.7
        let mut ends2 = ends;
        ends2[4] = StepEnd::Terminated;
        let mut b = [0.0; 5];
        gae(&r, &v, &boot, &ends2, g, l, &mut b);
        assert!((a[4] - b[4] - g * 0.7).abs() < 1e-14);
        assert!((a[3] - b[3] - gl * g * 0.7).abs() < 1e-14);
        assert_eq!(a[..3], b[..3]);
        // λ = 1, γ = 1, V = 0: the advantage is the return to the episode's end
        let mut c = [0.0; 5];
        gae(&r, &[0.0; 5], &[0.0; 5], &ends2, 1.0, 1.0, &mut c);
        assert_eq!(c, [3.5, 2.5, 0.5, 2.0, 3.0]);
    }
}
