//! Where the learner keeps its value baseline between fits: fitted in place at the end of
//! an update, or on a thread of its own while the next batch is collected.
//!
//! The fit on batch `k` is first needed by update `k + 1` (the values of batch `k + 1`
//! and its bootstraps), and the collection of batch `k + 1` needs only the policy. So the
//! fit can run beside the collection: the slot starts it on a thread and joins it the next
//! time the baseline is read. The fit is the same function of the same inputs either way
//! (its generator is derived from its seed and its count of fits), so a run gives the same
//! bits with the concurrent fit as without it, whatever the thread scheduling.

use super::value_baseline::Baseline;
use nac_policy::batch::ObsNormalizer;
use std::sync::{Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::Instant;

/// How one fit of the value baseline went
/// ([`BatchNaturalGradient::baseline_fit`](super::BatchNaturalGradient::baseline_fit)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BaselineFit {
    /// The update whose batch the baseline was fitted on ([`BatchNgUpdate::iteration`](super::BatchNgUpdate::iteration)).
    pub iteration: usize,
    /// Whether the baseline was refitted; `false`: the fit failed and the baseline kept its
    /// previous state ([`BatchNgUpdate::baseline_fitted`](super::BatchNgUpdate::baseline_fitted)).
    pub fitted: bool,
    /// The fit's own wall time in seconds (on its thread when it ran concurrently, so not
    /// part of the time the caller waited).
    pub seconds: f64,
}

/// A concurrent fit's inputs, owned so that its thread can take them; the buffers come back
/// with the fitted baseline and are reused by the next fit.
#[derive(Debug, Default)]
struct Inputs {
    z: Option<ObsNormalizer>,
    obs: Vec<f64>,
    times: Vec<f64>,
    targets: Vec<f64>,
}

type Fitted = (Baseline, Inputs, BaselineFit);

#[derive(Debug)]
enum State {
    Ready(Baseline),
    Fitting(JoinHandle<Fitted>),
    /// Only between taking a fitting thread's handle and storing what it returned, so only
    /// seen after that thread panicked.
    Lost,
}

#[derive(Debug)]
struct Inner {
    state: State,
    /// The inputs' buffers while no fit is in flight (a fitting thread holds them).
    spare: Inputs,
    last: Option<BaselineFit>,
}

impl Inner {
    /// Joins a fit in flight, so that the state is `Ready`.
    fn settle(&mut self) {
        if let State::Fitting(_) = self.state {
            let State::Fitting(handle) = std::mem::replace(&mut self.state, State::Lost) else {
                unreachable!("matched above")
            };
            let (baseline, spare, report) =
                handle.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic));
            self.state = State::Ready(baseline);
            self.spare = spare;
            self.last = Some(report);
        }
    }

    fn baseline(&self) -> &Baseline {
        match &self.state {
            State::Ready(baseline) => baseline,
            _ => panic!("the baseline's fitting thread panicked"),
        }
    }

    fn baseline_mut(&mut self) -> &mut Baseline {
        match &mut self.state {
            State::Ready(baseline) => baseline,
            _ => panic!("the baseline's fitting thread panicked"),
        }
    }
}

fn fit(
    baseline: &mut Baseline,
    z: &ObsNormalizer,
    obs: &[f64],
    times: &[f64],
    targets: &[f64],
    iteration: usize,
) -> BaselineFit {
    let t0 = Instant::now();
    let fitted = baseline.fit(z, obs, times, targets);
    BaselineFit { iteration, fitted, seconds: t0.elapsed().as_secs_f64() }
}

/// The learner's baseline, possibly being fitted on another thread (module docs). Reading
/// it waits for a fit in flight.
#[derive(Debug)]
pub(super) struct BaselineSlot {
    inner: Mutex<Inner>,
}

impl BaselineSlot {
    pub(super) fn new(baseline: Baseline) -> Self {
        Self {
            inner: Mutex::new(Inner { state: State::Ready(baseline), spare: Inputs::default(), last: None }),
        }
    }

    fn lock(&self) -> MutexGuard<'_, Inner> {
        // a panic while the lock was held left the state whole (settle is the only writer,
        // and it writes `Lost` until it has the new state), so the poison carries nothing
        self.inner.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    fn inner_mut(&mut self) -> &mut Inner {
        self.inner.get_mut().unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// A copy of the baseline, after a fit in flight has finished (a copy: no lock is held
    /// once this returns).
    pub(super) fn copy(&self) -> Baseline {
        let mut g = self.lock();
        g.settle();
        g.baseline().clone()
    }

    /// The baseline to use or change in place, after a fit in flight has finished.
    pub(super) fn get_mut(&mut self) -> &mut Baseline {
        let inner = self.inner_mut();
        inner.settle();
        inner.baseline_mut()
    }

    /// Fits the baseline to `targets` over the rows `obs` at times `times`, normalized by
    /// `z`, as the fit on update `iteration`'s batch: here (returns how it went), or with
    /// `concurrent` on a thread of its own (returns `None`; the inputs are copied into
    /// buffers the slot reuses, and the next read waits for the fit).
    pub(super) fn fit(
        &mut self,
        z: &ObsNormalizer,
        obs: &[f64],
        times: &[f64],
        targets: &[f64],
        iteration: usize,
        concurrent: bool,
    ) -> Option<BaselineFit> {
        let inner = self.inner_mut();
        inner.settle();
        if !concurrent {
            let report = fit(inner.baseline_mut(), z, obs, times, targets, iteration);
            inner.last = Some(report);
            return Some(report);
        }
        let State::Ready(mut baseline) = std::mem::replace(&mut inner.state, State::Lost) else {
            panic!("the baseline's fitting thread panicked")
        };
        let mut spare = std::mem::take(&mut inner.spare);
        match &mut spare.z {
            Some(own) => own.clone_from(z),
            None => spare.z = Some(z.clone()),
        }
        for (own, from) in [(&mut spare.obs, obs), (&mut spare.times, times), (&mut spare.targets, targets)] {
            own.clear();
            own.extend_from_slice(from);
        }
        inner.state = State::Fitting(std::thread::spawn(move || {
            let z = spare.z.as_ref().expect("set above");
            let report = fit(&mut baseline, z, &spare.obs, &spare.times, &spare.targets, iteration);
            (baseline, spare, report)
        }));
        None
    }

    /// The report of the latest fit that has been joined, without waiting for one in flight.
    pub(super) fn last_joined(&self) -> Option<BaselineFit> {
        self.lock().last
    }

    /// The report of the latest fit, after waiting for one in flight.
    pub(super) fn wait(&self) -> Option<BaselineFit> {
        let mut g = self.lock();
        g.settle();
        g.last
    }
}

impl Clone for BaselineSlot {
    /// A slot holding a copy of the baseline after a fit in flight has finished.
    fn clone(&self) -> Self {
        let (baseline, last) = (self.copy(), self.last_joined());
        Self { inner: Mutex::new(Inner { state: State::Ready(baseline), spare: Inputs::default(), last }) }
    }
}
