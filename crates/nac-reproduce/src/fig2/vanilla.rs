//! Fig. 2's baseline: the exact vanilla gradient ascents advanced in lockstep blocks, a trial
//! of every initial policy at one rate, and the search for the largest rate that passes
//! NAC's success rule ([`bisect_rate`]).

use super::{CONVERGED_STEP_NORM, Fig2Error, InitialPolicy, policy_of};
use crate::Progress;
use nac_algo::{
    AscentKind, Budget, ExactAscent, ExactAscentParams, ExactAscentUpdate, Executor, Pcg64, Termination,
};
use nac_env::Lqr;
use rayon::prelude::*;
use serde_json::json;

/// One vanilla learner: exact gradient ascent, advanced in blocks.
pub(super) struct VanillaRun<'a> {
    pub(super) lqr: &'a Lqr,
    pub(super) asc: ExactAscent,
    pub(super) budget: usize,
    pub(super) curve: Vec<(usize, f64)>,
    pub(super) reached_update: Option<usize>,
    pub(super) diverged: bool,
    /// Stop at the first update that reaches the target (the rate trials need no more).
    pub(super) stop_at_target: bool,
    /// The run converged (a step below [`CONVERGED_STEP_NORM`]); its curve holds its last `J`.
    pub(super) converged: bool,
    /// An oracle failure (the claim then fails).
    pub(super) failure: Option<Fig2Error>,
}

impl<'a> VanillaRun<'a> {
    pub(super) fn new(
        lqr: &'a Lqr,
        p: &InitialPolicy,
        rate: f64,
        max_updates: usize,
        stop_at_target: bool,
    ) -> Result<Self, String> {
        let mut params = ExactAscentParams::new(AscentKind::Vanilla, rate);
        params.normalized = false;
        let mut asc = ExactAscent::new(params, lqr, policy_of(p)?).map_err(|e| e.to_string())?;
        let j0 = asc.expected_return(lqr).map_err(|e| e.to_string())?;
        Ok(Self {
            lqr,
            asc,
            budget: max_updates,
            curve: vec![(0, j0)],
            reached_update: None,
            diverged: false,
            stop_at_target,
            converged: false,
            failure: None,
        })
    }

    /// Whether the run can make no further progress (diverged, failed, reached the target
    /// when asked to stop there, or at its budget).
    pub(super) fn finished(&self) -> bool {
        self.diverged
            || self.converged
            || self.failure.is_some()
            || (self.stop_at_target && self.reached_update.is_some())
            || self.asc.updates() >= self.budget
    }

    /// Advances up to `block` updates through the library's executor (stopping at a
    /// divergence, the budget, or — when asked — the target).
    pub(super) fn advance(&mut self, block: usize, target: f64) {
        if self.finished() {
            return;
        }
        let limit = (self.asc.updates() + block).min(self.budget);
        let stop_at_target = self.stop_at_target;
        let (curve, reached) = (&mut self.curve, &mut self.reached_update);
        let summary = Executor::new(Budget::updates(limit).with_min_step_norm(CONVERGED_STEP_NORM))
            .observe_every(1, |_: &ExactAscent, info: &ExactAscentUpdate| {
                let u = info.update;
                // keep the CSV small: every update up to 100, then about 100 per decade
                let first_reach = reached.is_none() && info.j >= target;
                if u <= 100 || u.is_multiple_of((u / 100).max(1)) || first_reach {
                    curve.push((u, info.j));
                }
                if first_reach {
                    *reached = Some(u);
                }
                !(stop_at_target && first_reach)
            })
            // the exact learner draws no random number
            .run(&mut self.asc, self.lqr, &mut Pcg64::new(0, 0));
        match summary.reason {
            Termination::Diverged(_) => self.diverged = true,
            Termination::Converged => {
                self.converged = true;
                // the converged point closes the curve
                if self.curve.last().map(|c| c.0) != Some(self.asc.updates())
                    && let Ok(j) = self.asc.expected_return(self.lqr)
                {
                    self.curve.push((self.asc.updates(), j));
                }
            }
            Termination::Error(e) => {
                self.failure =
                    Some(Fig2Error::Oracle { what: "vanilla ascent".into(), message: e.to_string() })
            }
            _ => {}
        }
    }
}

/// How one initial policy fared at one vanilla rate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VanillaOutcome {
    /// Reached the target at this update.
    Reached(usize),
    /// Left the stable set (or the oracle refused it) before reaching the target.
    Failed,
    /// Neither within the update budget.
    Budget,
}

/// One trial of the rate search: every policy at one rate.
#[derive(Debug, Clone, PartialEq)]
pub struct VanillaTrial {
    /// The rate tried.
    pub rate: f64,
    /// Per policy, in policy order.
    pub outcomes: Vec<VanillaOutcome>,
    /// Policies that had to reach the target for the rate to pass.
    pub required: usize,
    /// Whether at least `required` policies reached the target within the budget.
    pub pass: bool,
    /// Whether the trial stopped as soon as its verdict was certain (then `Budget` entries
    /// may be runs that were cut short).
    pub decided_early: bool,
}

impl VanillaTrial {
    /// Policies that reached the target.
    pub fn reached(&self) -> usize {
        self.outcomes.iter().filter(|o| matches!(o, VanillaOutcome::Reached(_))).count()
    }

    /// Policies that diverged.
    pub fn failed(&self) -> usize {
        self.outcomes.iter().filter(|o| **o == VanillaOutcome::Failed).count()
    }

    pub(super) fn evidence(&self) -> serde_json::Value {
        json!({ "rate": self.rate, "pass": self.pass, "reached": self.reached(), "diverged": self.failed(),
                "required": self.required, "policies": self.outcomes.len(), "decided_early": self.decided_early })
    }
}

/// Runs every initial policy at `rate` (in lockstep blocks, in parallel), each until it
/// reaches the target, diverges or exhausts `budget` updates. With `early` the trial stops
/// as soon as the verdict "at least `required` reach the target" is certain.
pub(super) fn vanilla_trial(
    lqr: &Lqr,
    policies: &[InitialPolicy],
    rate: f64,
    budget: usize,
    target: f64,
    required: usize,
    early: bool,
    tag: &str,
    progress: &dyn Progress,
) -> Result<VanillaTrial, String> {
    let mut runs: Vec<VanillaRun<'_>> =
        policies.iter().map(|p| VanillaRun::new(lqr, p, rate, budget, true)).collect::<Result<_, _>>()?;
    let block = 500;
    progress.stage(budget.div_ceil(block), &format!("{tag} trial {rate:.4}"));
    let mut decided_early = false;
    while !runs.iter().all(VanillaRun::finished) {
        runs.par_iter_mut().for_each(|r| r.advance(block, target));
        progress.tick();
        let reached = runs.iter().filter(|r| r.reached_update.is_some()).count();
        let open = runs.iter().filter(|r| !r.finished()).count();
        if early && (reached >= required || reached + open < required) && open > 0 {
            decided_early = true;
            break;
        }
    }
    progress.finish();
    let outcomes: Vec<VanillaOutcome> = runs
        .iter()
        .map(|r| match (r.reached_update, r.diverged || r.failure.is_some()) {
            (Some(u), _) => VanillaOutcome::Reached(u),
            (None, true) => VanillaOutcome::Failed,
            (None, false) => VanillaOutcome::Budget,
        })
        .collect();
    let reached = outcomes.iter().filter(|o| matches!(o, VanillaOutcome::Reached(_))).count();
    Ok(VanillaTrial { rate, outcomes, required, pass: reached >= required, decided_early })
}

/// The result of [`bisect_rate`].
#[derive(Debug, Clone, PartialEq)]
pub struct RateSearch {
    /// The largest rate found to pass (`lo` of the final bracket).
    pub rate: f64,
    /// The smallest rate found to fail (`hi` of the final bracket); `None` when the largest
    /// grid rate passes (the rate is then not bracketed from above).
    pub first_failing: Option<f64>,
    /// Every rate tried and its verdict, in order.
    pub trials: Vec<(f64, bool)>,
}

/// The largest rate that passes `trial`, assuming a pass is monotone in the rate (every
/// rate below a passing one passes): the grid is tried from its largest rate down until one
/// passes, which brackets the answer between it and the grid rate above; the bracket is then
/// bisected at its geometric midpoint until `(hi − lo)/lo ≤ rel_width`.
///
/// Errors: an empty grid, a rate that is not finite and positive or a `rel_width` that is
/// not positive (`Fig2Error::NoPassingRate` with the grid); no passing rate on the grid;
/// the first error of `trial`.
pub fn bisect_rate<F>(grid: &[f64], rel_width: f64, mut trial: F) -> Result<RateSearch, Fig2Error>
where
    F: FnMut(f64) -> Result<bool, Fig2Error>,
{
    let mut rates = grid.to_vec();
    if rates.is_empty()
        || rates.iter().any(|r| !(r.is_finite() && *r > 0.0))
        || rel_width.is_nan()
        || rel_width <= 0.0
    {
        return Err(Fig2Error::NoPassingRate { grid: grid.to_vec() });
    }
    rates.sort_by(|a, b| b.total_cmp(a));
    rates.dedup();
    let mut trials = Vec::new();
    let mut hi = None;
    let mut lo = None;
    for &r in &rates {
        let pass = trial(r)?;
        trials.push((r, pass));
        if pass {
            lo = Some(r);
            break;
        }
        hi = Some(r);
    }
    let Some(mut lo) = lo else { return Err(Fig2Error::NoPassingRate { grid: grid.to_vec() }) };
    if let Some(mut h) = hi {
        while (h - lo) / lo > rel_width {
            let mid = (lo * h).sqrt();
            let pass = trial(mid)?;
            trials.push((mid, pass));
            if pass {
                lo = mid;
            } else {
                h = mid;
            }
        }
        hi = Some(h);
    }
    Ok(RateSearch { rate: lo, first_failing: hi, trials })
}
