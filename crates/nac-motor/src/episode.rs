//! [`PrimitiveEpisode`]: one whole arm episode under a PD-tracked DMP as a one-step
//! environment whose action is the primitive's parameter vector (parameter-space
//! exploration), and the action-space policy of the same setup.

use nac_env::arm::MAX_LINKS;
use nac_env::{EnvError, Environment, ReachParams, ReachingTask, Step};
use nac_policy::{Dmp, DmpParams, GoalParam, PolicyError, PrimitiveController, PrimitivePolicy};
use rand::Rng;

/// The largest state `[q, q̇, t]` of a reaching task.
const MAX_STATE: usize = 2 * MAX_LINKS + 1;

/// Why a primitive episode could not be built or evaluated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum MotorError {
    /// The task's parameters were refused.
    #[error("reaching task: {0}")]
    Env(#[from] EnvError),
    /// The primitive's parameters (DMP constants, gains, θ, σ) were refused.
    #[error("motor primitive: {0}")]
    Policy(#[from] PolicyError),
    /// The PD gains' parameters were refused.
    #[error("invalid gains parameter {name}: {reason}")]
    InvalidGains {
        /// The parameter.
        name: &'static str,
        /// Why.
        reason: String,
    },
    /// The simulation diverged (non-finite state or `|q̇_i| > max_speed`) at this control
    /// step (0-based); the environment route reports it as the reward
    /// `−nac_env::DIVERGENCE_PENALTY`.
    #[error("the arm simulation diverged at control step {step}")]
    Diverged {
        /// The control step at which it diverged.
        step: usize,
    },
}

/// The PD gains of the tracking controller (`N × N` matrices, `τ = Kp e + Kd ė`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Gains {
    /// `Kp = ω² M(q0)`, `Kd = 2ζω M(q0)`, `M(q0)` the arm's mass matrix at the start: near
    /// `q0` the tracking error obeys `ë + 2ζω ė + ω² e ≈ 0` on every joint, so the sampled
    /// loop's speed does not grow with the number of links (joint-wise gains would make the
    /// light distal links far stiffer than the 100 Hz control loop can hold).
    Scaled {
        /// `ω > 0`, rad/s.
        omega: f64,
        /// `ζ ≥ 0`.
        zeta: f64,
    },
    /// Given gain matrices, row-major `N × N`
    /// (`nac_policy::PrimitiveController::diagonal` builds joint-wise ones).
    Explicit {
        /// `Kp`.
        kp: Vec<f64>,
        /// `Kd`.
        kd: Vec<f64>,
    },
}

impl Default for Gains {
    /// `Scaled { omega: 20, zeta: 1 }` (critically damped, a 0.1 s tracking lag; stable with
    /// the default arm's step for N = 1…10, tested in `nac_env::arm`).
    fn default() -> Self {
        Gains::Scaled { omega: 20.0, zeta: 1.0 }
    }
}

/// What one deterministic episode gave.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Evaluation {
    /// The return `Σ_t r_t` (undiscounted).
    pub ret: f64,
    /// `‖ee − target‖` at the end.
    pub final_distance: f64,
    /// `‖ee − point‖` at the via-point's step, if the task has one.
    pub via_distance: Option<f64>,
    /// `Σ_t c‖τ_t‖²dt`, the control cost part of `−ret`.
    pub control_cost: f64,
}

/// One state of a movement, for drawing.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Time, s.
    pub t: f64,
    /// Joint angles.
    pub q: Vec<f64>,
    /// End effector position.
    pub ee: [f64; 2],
}

/// A reaching task driven by a PD-tracked DMP per joint, as a one-step environment over the
/// primitive's parameters (parameter-space exploration: the design of issue 15).
///
/// State dimension 1 (always `[1.0]`), action = a full parameter vector `θ̃` of
/// [`num_params`](Self::num_params) entries (layout of [`nac_policy::dmp`]: weights N×K
/// joint-major, then the goal offsets unless fixed). One [`step`](Environment::step) runs the
/// whole episode of the [`ReachingTask`] with the deterministic torque of `θ̃` and returns
/// its return as the reward, `terminated = true`. A divergence gives the reward
/// `−DIVERGENCE_PENALTY` (of the diverging step) plus the costs before it; non-finite `θ̃`
/// diverges at step 0. `discount() = 1`.
///
/// [`action_space_policy`](Self::action_space_policy) gives the [`PrimitivePolicy`] over the
/// same task, controller and θ layout (per-step torque noise), for the other formulation:
/// with zero noise its return on [`task`](Self::task) equals [`evaluate`](Self::evaluate).
///
/// ```
/// use nac_motor::{Gains, PrimitiveEpisode};
/// use nac_env::ReachParams;
/// use nac_policy::DmpParams;
/// let ep = PrimitiveEpisode::new(ReachParams::reaching(2), DmpParams::with_basis(5), Gains::default()).unwrap();
/// assert_eq!(ep.num_params(), 2 * 5 + 2);
/// let hold = ep.evaluate(&ep.initial_params()).unwrap(); // θ = 0: the arm holds q0
/// let mut theta = ep.initial_params();
/// theta[10] = 0.14; // the goal offsets (shoulder, elbow) of the inverse kinematics of the
/// theta[11] = 1.29; // target (0, 0.8): the primitive moves the arm onto it
/// let moved = ep.evaluate(&theta).unwrap();
/// assert!(moved.final_distance < 0.05 && moved.ret > hold.ret, "{moved:?} vs {hold:?}");
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct PrimitiveEpisode {
    task: ReachingTask,
    ctrl: PrimitiveController,
}

/// How an internal rollout ended.
struct Outcome {
    ret: f64,
    control_cost: f64,
    via_distance: Option<f64>,
    diverged_at: Option<usize>,
    last: [f64; MAX_STATE],
}

impl PrimitiveEpisode {
    /// A task with learned goal offsets (θ = weights and goals).
    ///
    /// The DMP is sampled at the task's `dt` over its `horizon`; its `duration` is the
    /// movement's (it may be shorter than the episode: the primitive then rests at its goal).
    pub fn new(task: ReachParams, dmp: DmpParams, gains: Gains) -> Result<Self, MotorError> {
        Self::with_goal(task, dmp, gains, GoalParam::Learned)
    }

    /// As [`new`](Self::new) with a chosen [`GoalParam`] (e.g. fixed goals: θ = weights).
    pub fn with_goal(
        task: ReachParams,
        dmp: DmpParams,
        gains: Gains,
        goal: GoalParam,
    ) -> Result<Self, MotorError> {
        let task = ReachingTask::new(task)?;
        let p = task.params();
        let n = task.n_links();
        let dmp = Dmp::new(dmp, p.arm.dt, p.horizon)?;
        let (kp, kd) = match gains {
            Gains::Scaled { omega, zeta } => {
                if !(omega.is_finite() && omega > 0.0) {
                    return Err(MotorError::InvalidGains {
                        name: "omega",
                        reason: format!("must be > 0, got {omega:?}"),
                    });
                }
                if !(zeta.is_finite() && zeta >= 0.0) {
                    return Err(MotorError::InvalidGains {
                        name: "zeta",
                        reason: format!("must be >= 0, got {zeta:?}"),
                    });
                }
                let mut m = vec![0.0; n * n];
                task.arm().mass_matrix(&p.q0, &mut m);
                (
                    m.iter().map(|v| omega * omega * v).collect::<Vec<_>>(),
                    m.iter().map(|v| 2.0 * zeta * omega * v).collect::<Vec<_>>(),
                )
            }
            Gains::Explicit { kp, kd } => (kp, kd),
        };
        let ctrl = PrimitiveController::new(dmp, &p.q0, &kp, &kd, goal)?;
        Ok(Self { task, ctrl })
    }

    /// The reaching task.
    pub fn task(&self) -> &ReachingTask {
        &self.task
    }

    /// The controller (DMP, gains, θ layout).
    pub fn controller(&self) -> &PrimitiveController {
        &self.ctrl
    }

    /// `dim θ`.
    pub fn num_params(&self) -> usize {
        self.ctrl.num_params()
    }

    /// θ = 0: zero weights and offsets, the primitive stays at `q0` (and so does the arm).
    pub fn initial_params(&self) -> Vec<f64> {
        vec![0.0; self.num_params()]
    }

    /// The deterministic episode: at each control step the desired state of θ, the PD torque,
    /// one [`ReachingTask`] step. No allocation; `on_state` sees every state from the start.
    fn run(&self, theta: &[f64], mut on_state: impl FnMut(&[f64])) -> Outcome {
        let n = self.task.n_links();
        let dim = 2 * n + 1;
        let (mut x, mut x_next) = ([0.0; MAX_STATE], [0.0; MAX_STATE]);
        let (mut y, mut yd, mut tau) = ([0.0; MAX_LINKS], [0.0; MAX_LINKS], [0.0; MAX_LINKS]);
        self.task.start(&mut x[..dim]);
        on_state(&x[..dim]);
        let p = self.task.params();
        let (c, dt) = (p.control_cost, p.arm.dt);
        let mut rng = NoRng;
        let mut out = Outcome { ret: 0.0, control_cost: 0.0, via_distance: None, diverged_at: None, last: x };
        for k in 0..self.task.horizon() {
            self.ctrl.desired(theta, k, &mut y[..n], &mut yd[..n]);
            self.ctrl.torque(&y[..n], &yd[..n], &x[..n], &x[n..2 * n], &mut tau[..n]);
            let st = self.task.step(&x[..dim], &tau[..n], &mut rng, &mut x_next[..dim]);
            out.ret += st.reward;
            if self.task.diverged(&x_next[..dim]) {
                out.diverged_at = Some(k);
                break;
            }
            out.control_cost += c * tau[..n].iter().map(|v| v * v).sum::<f64>() * dt;
            std::mem::swap(&mut x, &mut x_next);
            on_state(&x[..dim]);
            if let Some(v) = p.via_point
                && v.step == k + 1
            {
                let ee = self.task.arm().end_effector(&x[..n]);
                out.via_distance = Some((ee[0] - v.point[0]).hypot(ee[1] - v.point[1]));
            }
            if st.terminated {
                break;
            }
        }
        out.last = x;
        out
    }

    /// The return of θ and its parts.
    ///
    /// Errors: θ of the wrong length or non-finite ([`MotorError::Policy`]); a divergence
    /// ([`MotorError::Diverged`]).
    pub fn evaluate(&self, theta: &[f64]) -> Result<Evaluation, MotorError> {
        self.ctrl.check_params(theta)?;
        let o = self.run(theta, |_| {});
        if let Some(step) = o.diverged_at {
            return Err(MotorError::Diverged { step });
        }
        let dim = 2 * self.task.n_links() + 1;
        Ok(Evaluation {
            ret: o.ret,
            final_distance: self.task.distance_to_target(&o.last[..dim]),
            via_distance: o.via_distance,
            control_cost: o.control_cost,
        })
    }

    /// The movement of θ: the state at every control step `k = 0..=H` (allocates; for
    /// drawing). Errors as [`evaluate`](Self::evaluate).
    pub fn trajectory(&self, theta: &[f64]) -> Result<Vec<Frame>, MotorError> {
        self.ctrl.check_params(theta)?;
        let n = self.task.n_links();
        let mut frames = Vec::with_capacity(self.task.horizon() + 1);
        let o = self.run(theta, |x| {
            frames.push(Frame { t: x[2 * n], q: x[..n].to_vec(), ee: self.task.arm().end_effector(&x[..n]) })
        });
        match o.diverged_at {
            Some(step) => Err(MotorError::Diverged { step }),
            None => Ok(frames),
        }
    }

    /// The action-space policy of the same task and controller at θ = 0, with torque noise
    /// σ (N·m) on every joint.
    ///
    /// The same σ on every joint is a much larger disturbance for the light distal links of a
    /// long arm (the default 7-link arm's last link has `m l² ≈ 3·10⁻³ kg·m²`): σ = 0.5 N·m
    /// diverges there, 0.02 does not; [`action_space_policy_with`](Self::action_space_policy_with)
    /// takes one σ per joint.
    pub fn action_space_policy(&self, sigma: f64) -> Result<PrimitivePolicy, MotorError> {
        self.action_space_policy_with(&vec![sigma; self.task.n_links()])
    }

    /// As [`action_space_policy`](Self::action_space_policy) with one σ per joint (N·m).
    pub fn action_space_policy_with(&self, sigmas: &[f64]) -> Result<PrimitivePolicy, MotorError> {
        Ok(PrimitivePolicy::new(self.ctrl.clone(), &self.initial_params(), sigmas)?)
    }
}

/// The task is deterministic: a generator that is never drawn from.
struct NoRng;

impl rand::TryRng for NoRng {
    type Error = std::convert::Infallible;
    fn try_next_u32(&mut self) -> Result<u32, Self::Error> {
        unreachable!("the reaching task draws no random numbers")
    }
    fn try_next_u64(&mut self) -> Result<u64, Self::Error> {
        unreachable!("the reaching task draws no random numbers")
    }
    fn try_fill_bytes(&mut self, _dst: &mut [u8]) -> Result<(), Self::Error> {
        unreachable!("the reaching task draws no random numbers")
    }
}

impl Environment for PrimitiveEpisode {
    fn state_dim(&self) -> usize {
        1
    }

    fn action_dim(&self) -> usize {
        self.num_params()
    }

    /// `1` (one step per episode; the weight of step 0 is 1 for any γ).
    fn discount(&self) -> f64 {
        1.0
    }

    /// `x = [1.0]`.
    fn reset<R: Rng + ?Sized>(&self, _rng: &mut R, x: &mut [f64]) {
        x[0] = 1.0;
    }

    /// The whole episode of `u = θ̃`; its return is the reward, `terminated = true`.
    fn step<R: Rng + ?Sized>(&self, _x: &[f64], u: &[f64], _rng: &mut R, x_next: &mut [f64]) -> Step {
        debug_assert_eq!(u.len(), self.num_params());
        x_next[0] = 1.0;
        let reward = if u.iter().all(|v| v.is_finite()) {
            self.run(u, |_| {}).ret
        } else {
            -nac_env::DIVERGENCE_PENALTY
        };
        Step { reward, terminated: true, truncated: false }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nac_algo::{EpisodicNac, EpisodicNacCriticConfig, EpisodicNacParams, Horizon, Learner, StepRule};
    use nac_policy::{LinearGaussian, Policy, SigmaParam};
    use rand::RngExt;
    use rand_pcg::Pcg64;

    fn episode(task: ReachParams, kb: usize) -> PrimitiveEpisode {
        PrimitiveEpisode::new(task, DmpParams::with_basis(kb), Gains::default()).unwrap()
    }

    /// The return of `policy`'s mean actions (σ → 0) summed over the `ReachingTask`'s steps:
    /// the action-space route.
    fn mean_action_return(task: &ReachingTask, policy: &PrimitivePolicy) -> f64 {
        let dim = task.state_dim();
        let (mut x, mut xn, mut u) = (vec![0.0; dim], vec![0.0; dim], vec![0.0; task.action_dim()]);
        let mut rng = Pcg64::new(0, 0);
        task.reset(&mut rng, &mut x);
        let mut ret = 0.0;
        loop {
            policy.mean(&x, &mut u);
            let st = task.step(&x, &u, &mut rng, &mut xn);
            ret += st.reward;
            std::mem::swap(&mut x, &mut xn);
            if st.terminated {
                return ret;
            }
        }
    }

    /// One controller, two routes to the return: `PrimitiveEpisode` (on-the-fly desired
    /// states, as `evaluate` and as an `Environment` step) and the `PrimitivePolicy`'s
    /// tabulated trajectory through the `ReachingTask`, for random θ, N = 1, 2, 5, 10, both
    /// tasks, learned and fixed goals.
    #[test]
    fn parameter_space_return_equals_the_action_space_return_without_noise() {
        let mut rng = Pcg64::new(11, 3);
        let mut finite = 0;
        for n in [1, 2, 5, 10] {
            for (task, goal) in [
                (ReachParams::reaching(n), GoalParam::Learned),
                (ReachParams::via_point(n), GoalParam::Learned),
                (ReachParams::reaching(n), GoalParam::Fixed(vec![0.3; n])),
            ] {
                let ep = PrimitiveEpisode::with_goal(task, DmpParams::with_basis(4), Gains::default(), goal)
                    .unwrap();
                let mut pi = ep.action_space_policy(0.5).unwrap();
                for _ in 0..5 {
                    let theta: Vec<f64> = (0..ep.num_params()).map(|_| rng.random_range(-0.3..0.3)).collect();
                    pi.set_params(&theta).unwrap();
                    let via_policy = mean_action_return(ep.task(), &pi);
                    let mut x = [0.0];
                    ep.reset(&mut rng, &mut x);
                    let st = ep.step(&[1.0], &theta, &mut rng, &mut x);
                    assert!(st.terminated);
                    assert!(
                        (st.reward - via_policy).abs() <= 1e-12 * (1.0 + via_policy.abs()),
                        "N = {n}: {} vs {via_policy}",
                        st.reward
                    );
                    match ep.evaluate(&theta) {
                        Ok(eval) => {
                            assert_eq!(eval.ret, st.reward);
                            assert!(eval.final_distance >= 0.0 && eval.control_cost >= 0.0);
                            assert_eq!(eval.via_distance.is_some(), ep.task().params().via_point.is_some());
                            finite += 1;
                        }
                        // a divergence is the same failure on both routes
                        Err(MotorError::Diverged { .. }) => {
                            assert!(via_policy <= -nac_env::DIVERGENCE_PENALTY)
                        }
                        Err(e) => panic!("{e}"),
                    }
                }
            }
        }
        assert!(finite >= 50, "only {finite} of 60 episodes stayed finite");
    }

    /// The check has power: a controller with other gains (a second implementation that
    /// differs) gives another return.
    #[test]
    fn the_two_route_check_sees_a_different_controller() {
        let ep = episode(ReachParams::reaching(2), 4);
        let other = PrimitiveEpisode::new(
            ReachParams::reaching(2),
            DmpParams::with_basis(4),
            Gains::Scaled { omega: 21.0, zeta: 1.0 },
        )
        .unwrap();
        let theta = vec![0.2; ep.num_params()];
        let mut pi = other.action_space_policy(0.5).unwrap();
        pi.set_params(&theta).unwrap();
        let a = ep.evaluate(&theta).unwrap().ret;
        let b = mean_action_return(ep.task(), &pi);
        assert!((a - b).abs() > 1e-6, "{a} vs {b}");
    }

    #[test]
    fn initial_params_hold_the_start_and_trajectory_draws_the_movement() {
        let ep = episode(ReachParams::reaching(3), 5);
        let theta = ep.initial_params();
        let frames = ep.trajectory(&theta).unwrap();
        assert_eq!(frames.len(), 101);
        let q0 = &ep.task().params().q0;
        for f in &frames {
            for (a, b) in f.q.iter().zip(q0) {
                assert!((a - b).abs() < 1e-12);
            }
        }
        let e = ep.evaluate(&theta).unwrap();
        assert!(e.control_cost == 0.0 && (e.ret + e.final_distance.powi(2)).abs() < 1e-12);
        assert!((frames[100].t - 1.0).abs() < 1e-12);
        let ee = ep.task().arm().end_effector(&frames[100].q);
        assert_eq!(frames[100].ee, ee);
    }

    #[test]
    fn divergence_and_bad_input_are_named() {
        let ep = episode(ReachParams::reaching(2), 3);
        let mut theta = ep.initial_params();
        theta[6] = 1e9; // a goal a billion radians away: torques that blow up
        assert!(matches!(ep.evaluate(&theta), Err(MotorError::Diverged { .. })));
        assert!(matches!(ep.trajectory(&theta), Err(MotorError::Diverged { .. })));
        let mut rng = Pcg64::new(1, 1);
        let mut x = [0.0];
        let st = ep.step(&[1.0], &theta, &mut rng, &mut x);
        assert!(st.reward.is_finite() && st.reward <= -nac_env::DIVERGENCE_PENALTY);
        theta[0] = f64::NAN;
        assert!(matches!(ep.evaluate(&theta), Err(MotorError::Policy(PolicyError::NonFinite { .. }))));
        assert_eq!(ep.step(&[1.0], &theta, &mut rng, &mut x).reward, -nac_env::DIVERGENCE_PENALTY);
        assert!(matches!(ep.evaluate(&[0.0; 3]), Err(MotorError::Policy(PolicyError::WrongLength { .. }))));
        let mut bad = ReachParams::reaching(2);
        bad.horizon = 0;
        assert!(matches!(
            PrimitiveEpisode::new(bad, DmpParams::default(), Gains::default()),
            Err(MotorError::Env(EnvError::InvalidParameter { name: "horizon", .. }))
        ));
        assert!(matches!(
            PrimitiveEpisode::new(ReachParams::reaching(2), DmpParams::with_basis(0), Gains::default()),
            Err(MotorError::Policy(PolicyError::InvalidArgument { name: "n_basis", .. }))
        ));
        assert!(matches!(
            PrimitiveEpisode::new(
                ReachParams::reaching(2),
                DmpParams::default(),
                Gains::Scaled { omega: 0.0, zeta: 1.0 }
            ),
            Err(MotorError::InvalidGains { name: "omega", .. })
        ));
        assert!(matches!(
            ep.action_space_policy(0.0),
            Err(MotorError::Policy(PolicyError::NonPositiveSigma { .. }))
        ));
    }

    /// Mean return of a policy over `n` fresh rollouts.
    fn mean_return<E: Environment, P: Policy>(env: &E, pi: &P, horizon: usize, n: usize, seed: u128) -> f64 {
        let dim = env.state_dim();
        let (mut x, mut xn, mut u) = (vec![0.0; dim], vec![0.0; dim], vec![0.0; env.action_dim()]);
        let mut rng = Pcg64::new(seed, 77);
        let mut total = 0.0;
        for _ in 0..n {
            env.reset(&mut rng, &mut x);
            for _ in 0..horizon {
                pi.sample(&x, &mut rng, &mut u);
                let st = env.step(&x, &u, &mut rng, &mut xn);
                total += st.reward;
                std::mem::swap(&mut x, &mut xn);
                if st.terminated {
                    break;
                }
            }
        }
        total / n as f64
    }

    /// Parameter space: episodic NAC with a Gaussian over θ (`LinearGaussian` over the
    /// constant state `[1.0]`, its gain the mean θ, log-σ learned, σ = 0.3 at the start) on
    /// the 2-link reach, `Horizon::Fixed(1)`, 78 rollouts per update, KL step 0.1: after 30
    /// updates the deterministic return of the mean has improved by more than 90% (measured:
    /// −0.509 → −0.025).
    #[test]
    fn episodic_nac_in_parameter_space_improves_the_two_link_reach() {
        let ep = episode(ReachParams::reaching(2), 5);
        let d = ep.num_params();
        let pi = LinearGaussian::new(1, d, &vec![0.0; d], &vec![0.3; d], SigmaParam::Log).unwrap();
        assert_eq!(pi.num_params(), 2 * d);
        let params = EpisodicNacParams {
            critic: EpisodicNacCriticConfig { horizon: Horizon::Fixed(1), baseline: true },
            step: StepRule::KlBounded { epsilon: 0.1 },
            rollouts_per_update: Some(3 * (2 * d + 2)),
        };
        let mut nac = EpisodicNac::new(params, &ep, pi).unwrap();
        let r0 = ep.evaluate(&ep.initial_params()).unwrap().ret;
        let mut rng = Pcg64::new(2024, 15);
        for _ in 0..30 {
            nac.next_update(&ep, &mut rng, usize::MAX).unwrap();
        }
        let mean = nac.policy().gain().to_vec();
        let r1 = ep.evaluate(&mean).unwrap();
        println!("parameter-space eNAC: return {r0} -> {} (distance {})", r1.ret, r1.final_distance);
        assert!(r1.ret > 0.1 * r0, "return {r0} -> {}", r1.ret);
    }

    /// Action space: episodic NAC with the `PrimitivePolicy` (per-step torque noise σ = 2 N·m)
    /// on the `ReachingTask`, `Horizon::Fixed(100)`, 42 rollouts per update, KL step 0.3 per
    /// step: after 30 updates the mean's return has improved by more than half (measured:
    /// −0.509 → −0.161; slower than in parameter space, the per-step noise is filtered by the
    /// arm).
    #[test]
    fn episodic_nac_in_action_space_improves_the_two_link_reach() {
        let ep = episode(ReachParams::reaching(2), 5);
        let pi = ep.action_space_policy(2.0).unwrap();
        let d = pi.num_params();
        let params = EpisodicNacParams {
            critic: EpisodicNacCriticConfig { horizon: Horizon::Fixed(ep.task().horizon()), baseline: true },
            step: StepRule::KlBounded { epsilon: 0.3 },
            rollouts_per_update: Some(3 * (d + 2)),
        };
        let task = ep.task().clone();
        let mut nac = EpisodicNac::new(params, &task, pi).unwrap();
        let r0 = ep.evaluate(&ep.initial_params()).unwrap().ret;
        let mut rng = Pcg64::new(2025, 15);
        for _ in 0..30 {
            nac.next_update(&task, &mut rng, usize::MAX).unwrap();
        }
        let r1 = ep.evaluate(nac.policy().params()).unwrap();
        let noisy = mean_return(&task, nac.policy(), 100, 20, 5);
        println!(
            "action-space eNAC: return {r0} -> {} (distance {}, noisy {noisy})",
            r1.ret, r1.final_distance
        );
        assert!(r1.ret > 0.5 * r0, "return {r0} -> {}", r1.ret);
    }
}
