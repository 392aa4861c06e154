//! Numerically stable softmax over a table row, shared by the tabular Gibbs and the ε-soft
//! policies (`π(b) ∝ exp(β l_b)` with inverse temperature `β`).

use crate::policy::index_of;
use rand::RngExt;

/// `log Σ_b exp(β l_b)`, computed after subtracting the maximum so that nothing overflows.
#[inline]
pub(crate) fn log_sum_exp(row: &[f64], beta: f64) -> f64 {
    let m = row.iter().fold(f64::NEG_INFINITY, |m, &l| m.max(beta * l));
    let s: f64 = row.iter().map(|&l| (beta * l - m).exp()).sum();
    m + s.ln()
}

/// Writes `π(b) = exp(β l_b − lse)` into `out`.
#[inline]
pub(crate) fn probs(row: &[f64], beta: f64, out: &mut [f64]) {
    debug_assert_eq!(out.len(), row.len());
    let lse = log_sum_exp(row, beta);
    for (p, &l) in out.iter_mut().zip(row) {
        *p = (beta * l - lse).exp();
    }
}

/// Draws an index from the softmax of `row` by inverting its cumulative distribution.
#[inline]
pub(crate) fn sample_index<R: rand::Rng + ?Sized>(row: &[f64], beta: f64, rng: &mut R) -> usize {
    let lse = log_sum_exp(row, beta);
    let v: f64 = rng.random();
    let mut cum = 0.0;
    let mut last_positive = 0;
    for (b, &l) in row.iter().enumerate() {
        let p = (beta * l - lse).exp();
        if p > 0.0 {
            last_positive = b;
        }
        cum += p;
        if v < cum {
            return b;
        }
    }
    // The cumulative sum fell short of 1 by rounding: take the last action with mass.
    last_positive
}

/// A `|S| × |A|` table of logits `l_sa` with the softmax policy `π(a|s) ∝ exp(β l_sa)`.
///
/// The score is `ψ_{s'b} = β 1[s'=s] (1[b=a] − π(b|s))` and the point Fisher is
/// `β² (diag π − ππᵀ)` on the state's block, zero elsewhere.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct SoftmaxTable {
    pub(crate) n_states: usize,
    pub(crate) n_actions: usize,
    pub(crate) table: Vec<f64>,
}

/// Checks that `β·t` is finite for every entry `t` of `table`, so that the softmax of `β·t`
/// never computes `inf − inf` (always true for `β = 1` and a finite table).
pub(crate) fn check_scaled(what: &'static str, table: &[f64], beta: f64) -> Result<(), crate::PolicyError> {
    match table.iter().position(|v| !(beta * v).is_finite()) {
        None => Ok(()),
        Some(index) => Err(crate::error::invalid(
            what,
            format!("entry {index}: {:e} times the inverse temperature {beta:e} overflows", table[index]),
        )),
    }
}

impl SoftmaxTable {
    /// A table of finite entries whose products with `beta` are finite.
    pub(crate) fn new(
        n_states: usize,
        n_actions: usize,
        table: &[f64],
        what: &'static str,
        beta: f64,
    ) -> Result<Self, crate::PolicyError> {
        if n_states == 0 {
            return Err(crate::error::invalid("n_states", "must be at least 1"));
        }
        if n_actions == 0 {
            return Err(crate::error::invalid("n_actions", "must be at least 1"));
        }
        let len = n_states
            .checked_mul(n_actions)
            .ok_or_else(|| crate::error::invalid("n_states", "|S|·|A| overflows usize"))?;
        crate::error::check_vec(what, table, len)?;
        check_scaled(what, table, beta)?;
        Ok(Self { n_states, n_actions, table: table.to_vec() })
    }

    /// Replaces the table (unchanged on error: wrong length, non-finite entries, or some
    /// `beta·θ` overflowing).
    pub(crate) fn set(&mut self, theta: &[f64], beta: f64) -> Result<(), crate::PolicyError> {
        crate::error::check_vec("theta", theta, self.table.len())?;
        check_scaled("theta", theta, beta)?;
        self.table.copy_from_slice(theta);
        Ok(())
    }

    /// `(Some(|S|), |A|)`, for [`Policy::discrete_sizes`](crate::Policy::discrete_sizes).
    pub(crate) fn discrete_sizes(&self) -> Option<(Option<usize>, usize)> {
        Some((Some(self.n_states), self.n_actions))
    }

    #[inline]
    pub(crate) fn row(&self, s: usize) -> &[f64] {
        &self.table[s * self.n_actions..(s + 1) * self.n_actions]
    }

    #[inline]
    pub(crate) fn state(&self, x: &[f64]) -> usize {
        debug_assert_eq!(x.len(), 1);
        index_of(x[0], self.n_states)
    }

    #[inline]
    pub(crate) fn sample<R: rand::Rng + ?Sized>(&self, beta: f64, x: &[f64], rng: &mut R, u: &mut [f64]) {
        debug_assert_eq!(u.len(), 1);
        let s = self.state(x);
        u[0] = sample_index(self.row(s), beta, rng) as f64;
    }

    #[inline]
    pub(crate) fn log_prob(&self, beta: f64, x: &[f64], u: &[f64]) -> f64 {
        debug_assert_eq!(u.len(), 1);
        let row = self.row(self.state(x));
        let a = index_of(u[0], self.n_actions);
        beta * row[a] - log_sum_exp(row, beta)
    }

    #[inline]
    pub(crate) fn score(&self, beta: f64, x: &[f64], u: &[f64], psi: &mut [f64]) {
        debug_assert_eq!(psi.len(), self.table.len());
        debug_assert_eq!(u.len(), 1);
        let s = self.state(x);
        let a = index_of(u[0], self.n_actions);
        psi.fill(0.0);
        let block = &mut psi[s * self.n_actions..(s + 1) * self.n_actions];
        probs(self.row(s), beta, block);
        for (b, p) in block.iter_mut().enumerate() {
            let ind = if b == a { 1.0 } else { 0.0 };
            *p = beta * (ind - *p);
        }
    }

    #[inline]
    pub(crate) fn all_action_fisher(&self, beta: f64, x: &[f64], out: &mut [f64]) {
        let p = self.table.len();
        debug_assert_eq!(out.len(), p * p);
        let s = self.state(x);
        let na = self.n_actions;
        let off = s * na;
        out.fill(0.0);
        let row = self.row(s);
        let lse = log_sum_exp(row, beta);
        let b2 = beta * beta;
        for b in 0..na {
            let pb = (beta * row[b] - lse).exp();
            for c in 0..na {
                let pc = (beta * row[c] - lse).exp();
                let diag = if b == c { pb } else { 0.0 };
                out[(off + b) * p + off + c] = b2 * (diag - pb * pc);
            }
        }
    }
}
