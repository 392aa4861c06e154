use super::*;
use crate::cmaes::{CmaEs, CmaEsParams};
use crate::episodic_nac::{EpisodicNac, EpisodicNacCritic, EpisodicNacCriticConfig, EpisodicNacParams};
use crate::learner::{Budget, Termination, run};
use crate::reinforce::Horizon;
use crate::step_rule::StepRule;
use nac_env::{BlackBox, Step, TestFunction};
use nac_policy::{SigmaMode, SigmaParam};
use rand_pcg::Pcg64;

/// An LQR-like task whose action is a feedback gain: `u_t = K x_t` with the constant
/// action `K` (1 × n), `x' = A x + B u`, reward `−(xᵀx + r u²)`, from a fixed start; the
/// learners cap the episode at their `max_episode_steps`.
struct GainLqr {
    a: Vec<f64>,
    b: Vec<f64>,
    r: f64,
    x0: Vec<f64>,
}

impl GainLqr {
    fn one_d() -> Self {
        Self { a: vec![1.1], b: vec![1.0], r: 0.1, x0: vec![1.0] }
    }
    fn two_d() -> Self {
        Self { a: vec![1.0, 0.1, 0.0, 1.0], b: vec![0.0, 0.1], r: 0.1, x0: vec![1.0, 0.0] }
    }
    fn n(&self) -> usize {
        self.x0.len()
    }
}

impl Environment for GainLqr {
    fn state_dim(&self) -> usize {
        self.n()
    }
    fn action_dim(&self) -> usize {
        self.n()
    }
    fn discount(&self) -> f64 {
        0.0
    }
    fn reset<R: Rng + ?Sized>(&self, _rng: &mut R, x: &mut [f64]) {
        x.copy_from_slice(&self.x0);
    }
    fn step<R: Rng + ?Sized>(&self, x: &[f64], k: &[f64], _rng: &mut R, x_next: &mut [f64]) -> Step {
        let n = self.n();
        let u: f64 = k.iter().zip(x).map(|(k, x)| k * x).sum();
        for i in 0..n {
            x_next[i] = (0..n).map(|j| self.a[i * n + j] * x[j]).sum::<f64>() + self.b[i] * u;
        }
        let cost = x.iter().map(|v| v * v).sum::<f64>() + self.r * u * u;
        Step { reward: -cost, terminated: false, truncated: false }
    }
}

const HORIZON: usize = 40;

/// The return of a gain, by the learners' own evaluation.
fn gain_return(env: &GainLqr, k: &[f64]) -> f64 {
    let mut buf = EpisodeBuffers::new(env);
    episode_return(env, &mut Pcg64::new(0, 0), k, HORIZON, &mut buf).unwrap().0
}

fn power_params() -> PowerParams {
    PowerParams { max_episode_steps: HORIZON, ..PowerParams::default() }
}

/// The best return of the 1-D gain task by a dense grid over `k` (a route that shares only
/// the episode evaluation with the learners).
fn grid_best_1d(env: &GainLqr) -> f64 {
    (0..=4000).map(|i| gain_return(env, &[-2.0 + i as f64 * 0.0005])).fold(f64::NEG_INFINITY, f64::max)
}

/// The best return of the 2-D gain task by a coarse grid over `[−20, 0]²` refined twice
/// around its best point.
fn grid_best_2d(env: &GainLqr) -> f64 {
    let (mut c, mut half, mut best) = ([-10.0, -10.0], 10.0, f64::NEG_INFINITY);
    for _ in 0..3 {
        let mut arg = c;
        for i in 0..=100 {
            for j in 0..=100 {
                let k = [c[0] - half + i as f64 * half / 50.0, c[1] - half + j as f64 * half / 50.0];
                let r = gain_return(env, &k);
                if r > best {
                    (best, arg) = (r, k);
                }
            }
        }
        (c, half) = (arg, half / 10.0);
    }
    best
}

/// The fraction of the possible improvement reached, `(R − R₀)/(R_best − R₀)` (the study's
/// progress measure).
fn progress(r0: f64, r: f64, best: f64) -> f64 {
    (r - r0) / (best - r0)
}

/// Runs PoWER for 100 updates and returns (initial return, final return of the mean), or
/// `None` when the run ended on an error (a walk so far off that the objective overflowed).
fn power_on<E: Environment>(
    env: &E,
    eval: impl Fn(&[f64]) -> f64,
    mean: &[f64],
    sigma: f64,
    flip: bool,
) -> Option<(f64, f64)> {
    let d = mean.len();
    let policy = GaussianParameters::new(env.state_dim(), mean, &vec![sigma; d], SigmaMode::Fixed).unwrap();
    let params = PowerParams { adapt_sigma: true, ..power_params() };
    let mut power = Power::new(params, env, policy).unwrap();
    if flip {
        power.flip_returns();
    }
    let s = run(&mut power, env, &mut Pcg64::new(4, 4), Budget::updates(100));
    match s.reason {
        Termination::UpdateBudget => Some((eval(mean), eval(power.mean()))),
        Termination::Error(AlgoError::NonFinite { .. }) => None,
        other => panic!("{other:?}"),
    }
}

/// PoWER improves the return: on the 1-D and 2-D gain tasks to 90% of the improvement the
/// grid's best allows, on the 5-D sphere and the rotated 3-D
/// ellipsoid by a factor of 100 in f. With the returns' sign flipped in the weights, the same
/// checks fail (the update walks towards the worst rollouts, until the objective overflows).
#[test]
fn power_improves_the_return_and_a_flipped_weighting_does_not() {
    let lqr1 = GainLqr::one_d();
    let best = grid_best_1d(&lqr1);
    let lqr2 = GainLqr::two_d();
    let best2 = grid_best_2d(&lqr2);
    let sphere = BlackBox::new(TestFunction::Sphere, 5).unwrap();
    let elli = BlackBox::new(TestFunction::Ellipsoid, 3).unwrap().rotated(9);
    for flip in [false, true] {
        let run1 = power_on(&lqr1, |k| gain_return(&lqr1, k), &[-0.2], 0.3, flip);
        let ok1 = run1.is_some_and(|(r0, r1)| progress(r0, r1, best) >= 0.9);
        let run2 = power_on(&lqr2, |k| gain_return(&lqr2, k), &[0.0, 0.0], 1.0, flip);
        let ok2 = run2.is_some_and(|(c0, c1)| progress(c0, c1, best2) >= 0.9);
        let run3 = power_on(&sphere, |t| -sphere.value(t), &[1.0; 5], 0.3, flip);
        let ok3 = run3.is_some_and(|(f0, f1)| -f1 <= 0.01 * -f0);
        let run4 = power_on(&elli, |t| -elli.value(t), &[0.1; 3], 0.05, flip);
        let ok4 = run4.is_some_and(|(e0, e1)| -e1 <= 0.01 * -e0);
        eprintln!(
            "PoWER (flipped: {flip}): 1-D gain {run1:?} (grid best {best:.4}); 2-D gain {run2:?} (grid best \
             {best2:.3}); sphere {run3:?}; rotated ellipsoid {run4:?} (None: the run overflowed)"
        );
        if flip {
            assert!(
                !ok1 && !ok2 && !ok3 && !ok4,
                "a flipped weighting passed a check: {ok1} {ok2} {ok3} {ok4}"
            );
        } else {
            assert!(ok1 && ok2 && ok3 && ok4, "PoWER failed to improve: {ok1} {ok2} {ok3} {ok4}");
        }
    }
}

/// CMA-ES improves the return of the gain tasks too: to 99% of the improvement the grid's
/// best allows (1-D and 2-D).
#[test]
fn cmaes_improves_the_gain_tasks() {
    let lqr1 = GainLqr::one_d();
    let best = grid_best_1d(&lqr1);
    let params = CmaEsParams { sigma0: 0.3, max_episode_steps: HORIZON, ..CmaEsParams::default() };
    let mut cma = CmaEs::new(params, &lqr1, &[-0.2]).unwrap();
    assert!(run(&mut cma, &lqr1, &mut Pcg64::new(8, 8), Budget::updates(100)).into_result().is_ok());
    let r = gain_return(&lqr1, cma.mean());
    let r0 = gain_return(&lqr1, &[-0.2]);
    assert!(progress(r0, r, best) >= 0.99, "CMA-ES {r0} -> {r} vs grid best {best}");
    let lqr2 = GainLqr::two_d();
    let mut cma = CmaEs::new(CmaEsParams { sigma0: 1.0, ..params }, &lqr2, &[0.0, 0.0]).unwrap();
    assert!(run(&mut cma, &lqr2, &mut Pcg64::new(8, 8), Budget::updates(100)).into_result().is_ok());
    let (c0, c1) = (gain_return(&lqr2, &[0.0, 0.0]), gain_return(&lqr2, cma.mean()));
    let best2 = grid_best_2d(&lqr2);
    assert!(progress(c0, c1, best2) >= 0.99, "CMA-ES 2-D: {c0} -> {c1} vs grid best {best2}");
    // every evaluation was capped at the horizon
    assert_eq!(Learner::<GainLqr>::progress(&cma).steps, HORIZON * cma.evaluations());
}

/// The memory keeps the best `n_best` rollouts seen so far, best first; σ adapts down on
/// the sphere; same seed, same bits.
#[test]
fn memory_sigma_and_determinism() {
    let env = BlackBox::new(TestFunction::Sphere, 3).unwrap();
    let go = |seed| {
        let policy = GaussianParameters::new(1, &[1.0; 3], &[0.5; 3], SigmaMode::Fixed).unwrap();
        let params =
            PowerParams { rollouts_per_update: 4, n_best: 6, adapt_sigma: true, ..PowerParams::default() };
        let mut p = Power::new(params, &env, policy).unwrap();
        let mut rng = Pcg64::new(seed, 3);
        let mut best = f64::NEG_INFINITY;
        for u in 0..40 {
            let up = p.next_update(&env, &mut rng, usize::MAX).unwrap().update.unwrap();
            assert_eq!(up.kept, (4 * (u + 1)).min(6));
            let kept = p.kept_returns();
            assert!(kept.windows(2).all(|w| w[0] >= w[1]));
            assert!(kept[0] >= best, "the best rollout was dropped");
            best = kept[0];
            assert_eq!(up.best_return, best);
        }
        (p.mean().to_vec(), p.sigmas().to_vec())
    };
    let (m, s) = go(1);
    assert!(s.iter().all(|&v| v < 0.25), "σ did not adapt: {s:?}");
    assert_eq!((m.clone(), s.clone()), go(1));
    assert_ne!(m, go(2).0);
}

#[test]
fn bad_params_and_non_finite_returns_are_typed_errors() {
    let env = BlackBox::new(TestFunction::Sphere, 2).unwrap();
    let policy = || GaussianParameters::new(1, &[0.0; 2], &[1.0; 2], SigmaMode::Fixed).unwrap();
    let name = |p: PowerParams| match Power::new(p, &env, policy()) {
        Err(AlgoError::InvalidHyperparameter { name, .. }) => name,
        other => panic!("{other:?}"),
    };
    let d = PowerParams::default();
    assert_eq!(name(PowerParams { rollouts_per_update: 0, ..d }), "rollouts_per_update");
    assert_eq!(name(PowerParams { n_best: 0, ..d }), "n_best");
    assert_eq!(name(PowerParams { transform: ReturnTransform::Exponential { beta: 0.0 }, ..d }), "beta");
    assert_eq!(name(PowerParams { transform: ReturnTransform::Exponential { beta: f64::NAN }, ..d }), "beta");
    assert_eq!(name(PowerParams { sigma_min: -1.0, ..d }), "sigma_min");
    assert_eq!(name(PowerParams { max_episode_steps: 0, ..d }), "max_episode_steps");
    let wide = GaussianParameters::new(1, &[0.0; 3], &[1.0; 3], SigmaMode::Fixed).unwrap();
    assert!(matches!(Power::new(d, &env, wide), Err(AlgoError::DimensionMismatch { .. })));
    let state2 = GaussianParameters::new(2, &[0.0; 2], &[1.0; 2], SigmaMode::Fixed).unwrap();
    assert!(matches!(Power::new(d, &env, state2), Err(AlgoError::DimensionMismatch { .. })));
    // an objective that overflows: a typed error, the memory and the mean unchanged
    let huge = GaussianParameters::new(1, &[1e200, 0.0], &[1.0; 2], SigmaMode::Fixed).unwrap();
    let mut p = Power::new(d, &env, huge).unwrap();
    let e = p.next_update(&env, &mut Pcg64::new(1, 1), usize::MAX).unwrap_err();
    assert!(matches!(e, AlgoError::NonFinite { .. }), "{e:?}");
    assert_eq!((p.mean(), p.kept_returns().len()), (&[1e200, 0.0][..], 0));
    // a NaN action reaches the environment through a user's own loop only; the shared
    // evaluation refuses it by name
    let mut buf = EpisodeBuffers::new(&env);
    assert_eq!(
        episode_return(&env, &mut Pcg64::new(1, 1), &[f64::NAN, 0.0], 10, &mut buf),
        Err(AlgoError::NonFinite { what: "reward of an evaluation step" })
    );
    // serde: unknown fields refused, defaults filled in
    use serde::Deserialize;
    let de = serde::de::value::MapDeserializer::<_, serde::de::value::Error>::new(
        [("n_best", 3usize)].into_iter(),
    );
    assert_eq!(PowerParams::deserialize(de).unwrap(), PowerParams { n_best: 3, ..d });
    let de =
        serde::de::value::MapDeserializer::<_, serde::de::value::Error>::new([("nbest", 3usize)].into_iter());
    assert!(PowerParams::deserialize(de).is_err());
}

/// The shift transform makes the worst kept rollout weigh 0 and equal returns weigh 1: with
/// two rollouts kept, the new mean is the better one.
#[test]
fn shift_transform() {
    let env = BlackBox::new(TestFunction::Sphere, 1).unwrap();
    let policy = GaussianParameters::new(1, &[2.0], &[0.5], SigmaMode::Fixed).unwrap();
    let params = PowerParams {
        rollouts_per_update: 2,
        n_best: 2,
        transform: ReturnTransform::Shift,
        ..PowerParams::default()
    };
    let mut p = Power::new(params, &env, policy).unwrap();
    p.next_update(&env, &mut Pcg64::new(3, 3), usize::MAX).unwrap();
    let best = p.memory[0];
    assert_eq!(p.mean(), &[best]);
    assert_eq!(-env.value(&[best]), p.kept_returns()[0]);
}

// ---- episodic NAC over GaussianParameters on the one-step environment -------------------

/// `∇f(μ)` and `H` of a quadratic `f` by central differences of `BlackBox::value` (exact
/// for a quadratic up to rounding): the oracle's route shares nothing with the sampler.
fn grad_hess(env: &BlackBox, mu: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let d = mu.len();
    let h = 0.1;
    let f = |t: &[f64]| env.value(t);
    let at = |i: usize, si: f64, j: usize, sj: f64| {
        let mut t = mu.to_vec();
        t[i] += si * h;
        t[j] += sj * h;
        f(&t)
    };
    let g: Vec<f64> = (0..d).map(|i| (at(i, 1.0, i, 0.0) - at(i, -1.0, i, 0.0)) / (2.0 * h)).collect();
    let mut hess = vec![0.0; d * d];
    for i in 0..d {
        for j in 0..d {
            hess[i * d + j] = (at(i, 1.0, j, 1.0) - at(i, 1.0, j, -1.0) - at(i, -1.0, j, 1.0)
                + at(i, -1.0, j, -1.0))
                / (4.0 * h * h);
        }
    }
    (g, hess)
}

/// The exact natural gradient of the smoothed objective `J(μ, σ) = −E[f(θ̃)] =
/// −f(μ) − ½ tr(H Σ)`: `w_μ = −Σ∇f(μ)` (`F_μ = Σ⁻¹`), and for a learned direct σ
/// `w_σ = F_σ⁻¹ ∂J/∂σ = (σ²/2)(−H_ii σ_i) = −H_ii σ_i³/2`; and `J` itself.
fn natural_gradient(env: &BlackBox, mu: &[f64], sigma: &[f64], learned: bool) -> (Vec<f64>, f64) {
    let d = mu.len();
    let (g, h) = grad_hess(env, mu);
    let mut w: Vec<f64> = (0..d).map(|i| -sigma[i] * sigma[i] * g[i]).collect();
    if learned {
        w.extend((0..d).map(|i| -h[i * d + i] * sigma[i].powi(3) / 2.0));
    }
    let j = -env.value(mu) - 0.5 * (0..d).map(|i| h[i * d + i] * sigma[i] * sigma[i]).sum::<f64>();
    (w, j)
}

fn critic_config() -> EpisodicNacCriticConfig {
    EpisodicNacCriticConfig { horizon: Horizon::Fixed(1), baseline: true }
}

/// On an axis-aligned quadratic with a learned σ the compatible features span the return
/// exactly (`−f(μ + ε)` is linear in `ε` and `ε²`), so `dim θ + 2` rollouts give the exact
/// natural gradient and `J` to rounding.
#[test]
fn episodic_nac_w_is_the_exact_natural_gradient_on_an_axis_aligned_quadratic() {
    for f in [TestFunction::Sphere, TestFunction::Ellipsoid] {
        let env = BlackBox::new(f, 3).unwrap().shifted(&[0.5, -0.2, 0.1]).unwrap();
        let (mu, sigma) = ([1.0, 0.3, -0.4], [0.3, 0.1, 0.02]);
        let pi = GaussianParameters::new(1, &mu, &sigma, SigmaMode::Learned(SigmaParam::Direct)).unwrap();
        let mut critic = EpisodicNacCritic::new(critic_config(), &env, &pi).unwrap();
        let est = critic.estimate(&env, &pi, critic.min_rollouts(), &mut Pcg64::new(1, 2)).unwrap();
        let (w, j) = natural_gradient(&env, &mu, &sigma, true);
        for k in 0..w.len() {
            assert!(
                (est.w[k] - w[k]).abs() < 1e-6 * (1.0 + w[k].abs()),
                "{f:?} w[{k}] = {} vs {}",
                est.w[k],
                w[k]
            );
        }
        assert!((est.j.unwrap() - j).abs() < 1e-6 * j.abs(), "{f:?}: J {} vs {j}", est.j.unwrap());
    }
}

/// On a rotated quadratic with σ fixed the off-diagonal part of `εᵀHε` is noise
/// uncorrelated with the score: `w` converges to the exact natural gradient, each entry
/// within 4 regression standard errors and the relative error below 5% at N = 10 000.
#[test]
fn episodic_nac_w_converges_to_the_natural_gradient_on_a_rotated_quadratic() {
    let env =
        BlackBox::new(TestFunction::Ellipsoid, 3).unwrap().shifted(&[0.2, 0.0, -0.3]).unwrap().rotated(4);
    // the residual's standard deviation relative to w scales like σ‖H‖/(‖H(μ − θ*)‖√N)
    let (mu, sigma) = ([1.0, 0.3, -0.4], [0.02, 0.02, 0.02]);
    let pi = GaussianParameters::new(1, &mu, &sigma, SigmaMode::Fixed).unwrap();
    let (w, _) = natural_gradient(&env, &mu, &sigma, false);
    let mut critic = EpisodicNacCritic::new(critic_config(), &env, &pi).unwrap();
    let est = critic.estimate(&env, &pi, 10_000, &mut Pcg64::new(3, 4)).unwrap();
    for k in 0..3 {
        let z = (est.w[k] - w[k]) / est.w_std_err[k];
        assert!(z.abs() < 4.0, "w[{k}] = {} vs {} (z = {z:.2})", est.w[k], w[k]);
    }
    let err = norm2(&est.w.iter().zip(&w).map(|(a, b)| a - b).collect::<Vec<_>>()) / norm2(&w);
    assert!(err < 0.05, "relative error {err}");
    // the check has power: a natural gradient off by 20% is rejected
    let off: Vec<f64> = w.iter().map(|v| 1.2 * v).collect();
    assert!((0..3).any(|k| ((est.w[k] - off[k]) / est.w_std_err[k]).abs() > 4.0));
}

/// The existing `EpisodicNac` learner runs unchanged on the one-step environment with
/// `Horizon::Fixed(1)` and improves the return.
#[test]
fn episodic_nac_learner_runs_on_the_black_box() {
    let env = BlackBox::new(TestFunction::Ellipsoid, 3).unwrap().rotated(2);
    let pi = GaussianParameters::new(1, &[0.3, 0.3, 0.3], &[0.05; 3], SigmaMode::Fixed).unwrap();
    let params = EpisodicNacParams {
        critic: critic_config(),
        step: StepRule::KlBounded { epsilon: 0.05 },
        rollouts_per_update: Some(30),
    };
    let mut nac = EpisodicNac::new(params, &env, pi).unwrap();
    let f0 = env.value(&[0.3; 3]);
    let s = run(&mut nac, &env, &mut Pcg64::new(6, 6), Budget::updates(200));
    assert_eq!(s.reason, Termination::UpdateBudget);
    assert_eq!(s.steps, 200 * 30);
    let f1 = env.value(nac.policy().mean());
    // with a fixed isotropic σ the natural gradient is the σ²-scaled vanilla gradient, so
    // the condition 10⁶ slows it down (CMA-ES learns the metric instead): 95% of f removed
    assert!(f1 < 0.05 * f0, "episodic NAC: f {f0} -> {f1}");
}
