//! Section 4: earlier algorithms as special cases of the natural actor-critic.
//!
//! Every claim compares two quantities computed by different routes; the algebraic
//! identities inside one oracle (the oracle's natural-gradient step equals its greedy gain;
//! `F⁺F·A` is the centred `A`) are unit tests of the oracle in `nac-algo`, not claims.
//!
//! - **Bradtke (4.2):** one NAC step `k + αw_k`, `α = 1/(2σ²h)`, with `w` from NAC's
//!   *sampled* LSTD-Q critic, against the greedy gain `BradtkeLearner` computes from its
//!   *own* sampled Q-function for the same policy ([`bradtke_step`]), on the cart-pole and
//!   random single-input systems; and Bradtke's Q-learning, learning from *noisy* sampled
//!   transitions, converges to the Riccati gain within the spread of its replicas
//!   ([`bradtke_learning`]).
//! - **Sutton's actor-critic (4.1):** the natural gradient of the tabular Gibbs policy
//!   estimated from samples — NAC's LSTD-Q `w`, and the mean TD error per `(x, u)` of the
//!   actor-critic's TD(0) critic (`E[δ|x,u] = A(x,u)`) — against the advantage of the discrete
//!   oracle's Bellman solve, in Monte Carlo standard errors, plus the oracle's `∇J_norm`
//!   against finite differences of `J_norm` ([`tabular_check`]). On a GARNET MDP, Sutton's
//!   actor-critic, ε-soft SARSA and NAC are compared by the oracle's return of their
//!   learned policies.
//!
//! [`Fault`] injects a fault on either side of a comparison: on the exact side a wrong
//! advantage or a wrong γ in the tabular oracle; on the sampled side a wrong greedy gain,
//! samples of the wrong system (`B` off by 5%) or samples with negated rewards. Every claim
//! has a twin on its sampled side; the tests below show each fault makes its claim fail.

use crate::{Claim, ClaimKind, Experiment, ExperimentOutput, rng_for};
use nac_algo::bradtke::bradtke_step_size;
use nac_algo::convergence::ConvergenceTest;
use nac_algo::lstd_q::CriticSolver;
use nac_algo::tabular_natural::{Centering, center_per_state, exact_gradient, policy_table};
use nac_algo::{
    ActorCritic, ActorCriticParams, BradtkeIteration, BradtkeLearner, BradtkeParams, Budget, Executor, Nac,
    NacParams, NacUpdate, Sarsa, SarsaParams, Schedule, Termination,
};
use nac_env::{CartPoleLinear, DiscreteMdp, Environment, Lqr, LqrParams};
use nac_experiment::figure::{Figure, PlotSpec, Scale, Series};
use nac_experiment::output::{Csv, Files, fmt_num};
use nac_linalg::Matrix;
use nac_policy::{GibbsTabular, LinearGaussian, OneHotBasis, Policy, QuadraticBasis, SigmaParam};
use rand::RngExt;
use rayon::prelude::*;
use serde_json::json;

/// A curve of `(x, y)` points.
type Curve = Vec<(f64, f64)>;

fn err<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

/// A fault injected into a Section 4 check, to show that its claim can fail.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fault {
    /// No fault: the check as reported.
    None,
    /// 4.1: the exact advantage handed to the comparison is scaled by 1.25 (and so is the
    /// oracle's `∇J_norm` built from it).
    WrongAdvantage,
    /// 4.1: the tabular oracle evaluates the policy with `γ − 0.1` instead of the MDP's `γ`.
    WrongGamma,
    /// 4.2: Bradtke's greedy gain is off by 1% in its first component.
    WrongGreedyGain,
    /// Sampled side, 4.2: the learner's transitions come from the system with `B` scaled by
    /// [`WRONG_B_SCALE`] (NAC's in `bradtke_step`, Bradtke's in `bradtke_learning`); the
    /// other side and the oracle keep the true system.
    WrongSampledDynamics,
    /// Sampled side, 4.1: the learners sample rewards of the opposite sign (NAC's and the
    /// actor-critic's estimates in `natural_gradient`, the three learners of
    /// `actor_critic`); the oracle evaluates the true MDP.
    NegatedSampledRewards,
}

/// The input matrix of [`Fault::WrongSampledDynamics`]'s system is `B` times this.
pub const WRONG_B_SCALE: f64 = 1.05;

/// `mdp` with its rewards negated (the same transitions, start and discount).
fn negated(mdp: &DiscreteMdp) -> Result<DiscreteMdp, String> {
    let r: Vec<f64> = mdp.rewards().iter().map(|r| -r).collect();
    DiscreteMdp::new(mdp.n_states(), mdp.n_actions(), mdp.transitions(), &r, mdp.start(), mdp.discount())
        .map_err(err)
}

/// The MDP the learners sample: `mdp`, or its negation under [`Fault::NegatedSampledRewards`].
fn sampled_mdp(mdp: &DiscreteMdp, fault: Fault) -> Result<DiscreteMdp, String> {
    if fault == Fault::NegatedSampledRewards { negated(mdp) } else { Ok(mdp.clone()) }
}

/// `lqr` with its input matrix scaled by `b_scale` and transition noise `W = sd² I` (the
/// same `A`, `Q`, `R`, `γ` and start distribution).
fn lqr_variant(lqr: &Lqr, b_scale: f64, noise_sd: f64) -> Result<Lqr, String> {
    let n = lqr.n();
    let mut p = LqrParams::new(
        lqr.a().clone(),
        lqr.b().scaled(b_scale),
        lqr.q().clone(),
        lqr.r().clone(),
        lqr.gamma(),
    );
    p.mu0 = Some(lqr.mu0().to_vec());
    p.s0 = Some(lqr.s0().clone());
    p.w =
        Some(if noise_sd > 0.0 { Matrix::identity(n).scaled(noise_sd * noise_sd) } else { lqr.w().clone() });
    Lqr::new(p).map_err(err)
}

/// Sampled-vs-exact agreement of one estimator over replicas: per entry, the replica mean of
/// the centred estimate against the centred exact table, in units of its Monte Carlo
/// standard error.
#[derive(Debug, Clone, Default)]
pub struct SampledVsExact {
    /// Largest `|mean − exact|` over entries (and GARNETs).
    pub max_abs_error: f64,
    /// Its Monte Carlo standard error (replica spread / √replicas).
    pub se_at_max: f64,
    /// Largest `|mean − exact| / SE` over entries.
    pub max_z: f64,
    /// Largest `|exact|` (the scale of the advantage).
    pub max_abs_exact: f64,
}

impl SampledVsExact {
    fn absorb(&mut self, replicas: &[Vec<f64>], exact: &[f64]) {
        let r = replicas.len() as f64;
        for (e, &ex) in exact.iter().enumerate() {
            let mean = replicas.iter().map(|v| v[e]).sum::<f64>() / r;
            let var = replicas.iter().map(|v| (v[e] - mean).powi(2)).sum::<f64>() / (r - 1.0);
            let se = (var / r).sqrt();
            let err = (mean - ex).abs();
            // an entry with SE 0 and any error is infinitely many SE off
            let z = if err == 0.0 { 0.0 } else { err / se };
            if z > self.max_z {
                self.max_z = z;
            }
            if err > self.max_abs_error {
                self.max_abs_error = err;
                self.se_at_max = se;
            }
            self.max_abs_exact = self.max_abs_exact.max(ex.abs());
        }
    }

    fn json(&self) -> serde_json::Value {
        json!({ "max_abs_error": self.max_abs_error, "mc_standard_error": self.se_at_max,
                "max_z": self.max_z, "max_abs_advantage": self.max_abs_exact })
    }
}

/// The largest `|mean − exact|/SE` a Section 4.1 estimate may show: 5 standard errors (with
/// 20 replicas the t-distribution with 19 degrees of freedom puts < 10⁻⁴ beyond 5 per entry).
pub const MAX_Z: f64 = 5.0;
/// Largest relative `max|∇J − FD|/max|∇J|` of the finite-difference check (step 10⁻⁵: the
/// truncation error is O(h²) ≈ 10⁻¹⁰, rounding ≈ 10⁻¹¹).
pub const FD_TOLERANCE: f64 = 1e-6;

/// What Section 4.1's check measured.
#[derive(Debug, Clone, Default)]
pub struct TabularCheck {
    /// NAC's LSTD-Q critic `w` (tabular Gibbs, one-hot values, min-norm) vs the oracle's `A`.
    pub nac: SampledVsExact,
    /// Sutton's actor-critic: the mean TD error per `(s, a)` of its TD(0) critic vs the oracle's `A`.
    pub actor_critic: SampledVsExact,
    /// Largest relative difference of the oracle's `∇J_norm` and central differences of `J_norm`.
    pub fd_rel_error: f64,
    /// GARNETs checked.
    pub garnets: usize,
    /// Replicas per estimator and GARNET.
    pub replicas: usize,
    /// Samples per replica (NAC; the actor-critic uses twice as many).
    pub samples: usize,
}

impl TabularCheck {
    /// The pass rule of `sec4.natural_gradient`.
    pub fn pass(&self) -> bool {
        self.nac.max_z <= MAX_Z && self.actor_critic.max_z <= MAX_Z && self.fd_rel_error <= FD_TOLERANCE
    }
}

/// `mdp` with another discount (the same transitions, rewards and start).
fn with_gamma(mdp: &DiscreteMdp, gamma: f64) -> Result<DiscreteMdp, String> {
    DiscreteMdp::new(mdp.n_states(), mdp.n_actions(), mdp.transitions(), mdp.rewards(), mdp.start(), gamma)
        .map_err(err)
}

fn centred(t: &[f64], m: usize) -> Result<Vec<f64>, String> {
    center_per_state(t, m, Centering::Uniform).map_err(err)
}

/// Section 4.1 measured: on several GARNETs and random Gibbs tables, the natural gradient
/// *estimated from samples* — NAC's LSTD-Q `w` and the mean TD error of Sutton's
/// actor-critic per `(s, a)` — against the advantage the discrete oracle computes from its
/// Bellman solve (`A = Q − V`), both modulo a per-state constant; and the oracle's
/// `∇J_norm` (policy-gradient theorem) against central finite differences of its `J_norm`.
pub fn tabular_check(seed: u64, quick: bool, fault: Fault) -> Result<TabularCheck, String> {
    let garnets = if quick { 2 } else { 4 };
    let replicas = 20;
    let samples = if quick { 8_000 } else { 20_000 };
    let mut out = TabularCheck { garnets, replicas, samples, ..TabularCheck::default() };
    for g in 0..garnets {
        let mut rng = rng_for(seed, "sec4-natural-gradient", g as u64);
        let (n, m) = (rng.random_range(3..=6usize), rng.random_range(2..=3usize));
        let mdp = DiscreteMdp::garnet(n, m, m.min(n), 0.9, &mut rng).map_err(err)?;
        let theta: Vec<f64> = (0..n * m).map(|_| rng.random_range(-1.0..1.0)).collect();
        let pi = GibbsTabular::new(n, m, &theta).map_err(err)?;
        // the oracle (or its injected fault)
        let oracle_mdp =
            if fault == Fault::WrongGamma { with_gamma(&mdp, mdp.discount() - 0.1)? } else { mdp.clone() };
        let j_norm = |th: &[f64]| -> Result<f64, String> {
            let p = GibbsTabular::new(n, m, th).map_err(err)?;
            Ok(oracle_mdp.evaluate(&policy_table(&p, n, m).map_err(err)?).map_err(err)?.j_norm)
        };
        let mut evaluation = oracle_mdp.evaluate(&policy_table(&pi, n, m).map_err(err)?).map_err(err)?;
        // what the estimators sample (or its injected fault)
        let sampled = sampled_mdp(&mdp, fault)?;
        if fault == Fault::WrongAdvantage {
            evaluation.advantage.iter_mut().for_each(|a| *a *= 1.25);
        }
        let exact = centred(&evaluation.advantage, m)?;

        // ∇J_norm (Eq. 4 from d^π and A) against central differences of J_norm
        let grad = exact_gradient(&pi, &evaluation).map_err(err)?;
        let h = 1e-5;
        let scale = grad.iter().fold(0.0f64, |a, g| a.max(g.abs()));
        for i in 0..n * m {
            let (mut up, mut down) = (theta.clone(), theta.clone());
            up[i] += h;
            down[i] -= h;
            let fd = (j_norm(&up)? - j_norm(&down)?) / (2.0 * h);
            out.fd_rel_error = out.fd_rel_error.max((fd - grad[i]).abs() / scale);
        }

        // NAC's critic: LSTD-Q over one-hot values and the Gibbs scores, fixed policy
        let nac_w: Vec<Vec<f64>> = (0..replicas)
            .into_par_iter()
            .map(|r| -> Result<Vec<f64>, String> {
                let params = NacParams {
                    solver: CriticSolver::MinNorm { rcond: 1e-10 },
                    convergence: ConvergenceTest::Every { n: usize::MAX },
                    ..NacParams::fixed(0.1)
                };
                let mut nac =
                    Nac::new(params, &sampled, pi.clone(), OneHotBasis::new(n).map_err(err)?).map_err(err)?;
                let mut rng = rng_for(seed, &format!("sec4-ng-nac-{g}"), r as u64);
                for _ in 0..samples {
                    nac.step(&sampled, &mut rng).map_err(err)?;
                }
                let mut critic = nac.critic().clone();
                // one null direction per state (the Gibbs scores sum to zero over actions)
                critic.set_min_rank(n + n * (m - 1)).map_err(err)?;
                critic.solve().map_err(err)?;
                centred(critic.natural_gradient(), m)
            })
            .collect::<Result<_, _>>()?;
        out.nac.absorb(&nac_w, &exact);

        // Sutton's actor-critic with its actor frozen (step 0): its TD(0) critic learns V over
        // `samples` steps; then, with the critic frozen too, the TD errors δ = r + γV(x') − V(x)
        // of `samples` more steps are averaged per (s, a), estimating E[δ|s,a] = A(s,a)
        let ac_a: Vec<Vec<f64>> = (0..replicas)
            .into_par_iter()
            .map(|r| -> Result<Vec<f64>, String> {
                let learn = ActorCriticParams {
                    actor_step: Schedule::Constant(0.0),
                    critic_step: Schedule::Decaying { initial: 0.5, tau: 1e3, power: 0.7, floor: 0.0 },
                    restart_probability: 1.0 - mdp.discount(),
                    ..ActorCriticParams::default()
                };
                let mut ac = ActorCritic::new(learn, &sampled, pi.clone()).map_err(err)?;
                let mut rng = rng_for(seed, &format!("sec4-ng-ac-{g}"), r as u64);
                for _ in 0..samples {
                    ac.step(&sampled, &mut rng).map_err(err)?;
                }
                let frozen = ActorCriticParams { critic_step: Schedule::Constant(0.0), ..learn };
                let mut probe = ActorCritic::new(frozen, &sampled, pi.clone()).map_err(err)?;
                probe.set_values(ac.values()).map_err(err)?;
                let (mut sum, mut count) = (vec![0.0; n * m], vec![0usize; n * m]);
                for _ in 0..samples {
                    let tr = probe.step(&sampled, &mut rng).map_err(err)?;
                    sum[tr.state * m + tr.action] += tr.td_error;
                    count[tr.state * m + tr.action] += 1;
                }
                if let Some(e) = count.iter().position(|&c| c == 0) {
                    return Err(format!(
                        "sec4: the actor-critic never visited (s, a) = ({}, {})",
                        e / m,
                        e % m
                    ));
                }
                let mean: Vec<f64> = sum.iter().zip(&count).map(|(s, &c)| s / c as f64).collect();
                centred(&mean, m)
            })
            .collect::<Result<_, _>>()?;
        out.actor_critic.absorb(&ac_a, &exact);
    }
    Ok(out)
}

/// Largest relative difference `max|K_NAC − K_Bradtke| / max|K_Bradtke|` Section 4.2 allows.
/// Both estimators are exact for deterministic transitions once their systems have full
/// rank (every sample satisfies the Bellman equation of the quadratic Q exactly); what
/// remains is rounding amplified by the critics' conditioning, observed ≲ 10⁻¹¹.
pub const BRADTKE_TOLERANCE: f64 = 1e-8;

/// Section 4.2 measured: for the same policy `(k, σ)`, one NAC step `k + αw_k` with the
/// *sampled* LSTD-Q natural gradient and `α = 1/(2σ²h)` (`h = R + γbᵀPb` from the oracle, the
/// step size only) against the greedy gain `BradtkeLearner` computes from its *own* sampled
/// Q-function (one policy-iteration step), on the cart-pole and random single-input LQRs.
/// Returns the largest relative difference and writes one row per system.
pub fn bradtke_step(seed: u64, quick: bool, fault: Fault, csv: &mut Csv) -> Result<f64, String> {
    let mut worst: f64 = 0.0;
    let mut check =
        |name: String, lqr: &Lqr, k: &[f64], sigma: f64, scales: Option<f64>, i: u64| -> Result<(), String> {
            let n = lqr.n();
            let km = Matrix::from_row_major(1, n, k.to_vec()).map_err(err)?;
            let ev = lqr.evaluate(&km, &[sigma]).map_err(err)?;
            let alpha = bradtke_step_size(&ev).map_err(err)?;
            // NAC's critic on the noise-free system (restarts with probability 0.05 keep the
            // states near the start distribution; a truncation, so the critic stays exact)
            let nac_system = if fault == Fault::WrongSampledDynamics {
                lqr_variant(lqr, WRONG_B_SCALE, 0.0)?
            } else {
                lqr.clone()
            };
            let env = nac_env::Restarting::new(nac_system, 0.05).map_err(err)?;
            let policy = LinearGaussian::new(n, 1, k, &[sigma], SigmaParam::Direct).map_err(err)?;
            let params = NacParams {
                solver: CriticSolver::Exact { ridge: 0.0 },
                convergence: ConvergenceTest::Every { n: usize::MAX },
                ..NacParams::fixed(0.1)
            };
            let basis = QuadraticBasis::new(n, scales.unwrap_or(1.0)).map_err(err)?;
            let mut nac = Nac::new(params, &env, policy, basis).map_err(err)?;
            let mut rng = rng_for(seed, "sec4-bradtke-nac", i);
            for _ in 0..600 {
                nac.step(&env, &mut rng).map_err(err)?;
            }
            let mut critic = nac.critic().clone();
            critic.solve().map_err(err)?;
            let w = critic.natural_gradient();
            let k_nac: Vec<f64> = k.iter().zip(w).map(|(k, w)| k + alpha * w).collect();
            // Bradtke's Q-learning: one policy evaluation from its own samples, then greedy
            let bp = BradtkeParams {
                sigma_explore: 0.5,
                samples_per_iteration: 300,
                rollout_length: 100,
                feature_scales: scales.map(|s| {
                    let mut v = vec![s; n];
                    v.push(1.0);
                    v
                }),
                ..BradtkeParams::default()
            };
            let mut bradtke = BradtkeLearner::new(bp, lqr, k).map_err(err)?;
            let summary =
                nac_algo::run(&mut bradtke, lqr, &mut rng_for(seed, "sec4-bradtke-q", i), Budget::updates(1));
            if summary.updates != 1 {
                return Err(format!(
                    "sec4: Bradtke on {name} made no policy improvement ({:?})",
                    summary.reason
                ));
            }
            let mut k_greedy = bradtke.gain().to_vec();
            if fault == Fault::WrongGreedyGain {
                k_greedy[0] *= 1.01;
            }
            let scale = k_greedy.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            let d = k_nac.iter().zip(&k_greedy).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max) / scale;
            worst = worst.max(d);
            csv.row(&[name, fmt_num(sigma), fmt_num(d)]);
            Ok(())
        };
    let cp = CartPoleLinear::peters2003();
    let k_star = cp.lqr().optimal().map_err(err)?.k.into_vec();
    for (i, (f, sigma)) in [(1.0, 0.1), (1.2, 0.5), (0.8, 1.0)].into_iter().enumerate() {
        let k: Vec<f64> = k_star.iter().map(|v| v * f).collect();
        check(format!("cartpole-{i}"), cp.lqr(), &k, sigma, Some(0.1), i as u64)?;
    }
    let mut rng = rng_for(seed, "sec4-bradtke-systems", 0);
    let mut made = 0;
    while made < if quick { 5 } else { 40 } {
        let n = rng.random_range(1..=4usize);
        let a = Matrix::from_row_major(n, n, (0..n * n).map(|_| rng.random_range(-1.0..1.0)).collect())
            .map_err(err)?;
        let b = Matrix::from_row_major(n, 1, (0..n).map(|_| rng.random_range(-1.0..1.0)).collect())
            .map_err(err)?;
        let mut p = LqrParams::new(a, b, Matrix::identity(n), Matrix::from_diag(&[0.1]), 0.9);
        p.s0 = Some(Matrix::identity(n));
        let lqr = Lqr::new(p).map_err(err)?;
        let Ok(opt) = lqr.optimal() else { continue };
        let k: Vec<f64> = opt.k.as_slice().iter().map(|v| v * rng.random_range(0.7..1.3)).collect();
        let km = Matrix::from_row_major(1, n, k.clone()).map_err(err)?;
        if !lqr.scaled_radius(&km).is_ok_and(|r| r < 0.98) {
            continue;
        }
        let sigma = rng.random_range(0.1..1.0);
        check(format!("random-{made}"), &lqr, &k, sigma, None, 100 + made as u64)?;
        made += 1;
    }
    Ok(worst)
}

/// Standard deviation of the transition noise Bradtke's Q-learning learns from in
/// [`bradtke_learning`] (`W = sd² I` on the cart-pole's states, whose start spread is 0.1).
/// The TD targets carry the noise through `2x'ᵀPw` with `P`'s entries in the thousands, so
/// already `10⁻⁴` gives the learned gain a spread of about 0.5% over replicas (`10⁻³`, the
/// noisy Fig. 2's, leaves the 10 000-sample evaluations too noisy to keep `H_uu` definite).
pub const BRADTKE_NOISE_SD: f64 = 1e-4;
/// Independent replicas (sampling streams) of [`bradtke_learning`].
pub const BRADTKE_REPLICAS: usize = 20;
/// Transitions per policy evaluation of [`bradtke_learning`].
pub const BRADTKE_SAMPLES: usize = 10_000;
/// Policy-iteration steps per replica of [`bradtke_learning`] (noise-free, policy iteration
/// from its start settles in 5).
pub const BRADTKE_ITERATIONS: usize = 10;
/// Largest relative error `‖mean K̂ − K*‖/‖K*‖` of the replicas' mean gain
/// [`bradtke_learning`] allows besides the `z` bound: an estimator too noisy to say anything
/// cannot pass by the width of its spread alone.
pub const BRADTKE_MEAN_TOLERANCE: f64 = 1e-2;

/// What Section 4.2's learning check measured: Bradtke's Q-learning from noisy samples,
/// [`BRADTKE_REPLICAS`] replicas, against the Riccati gain `K*`.
#[derive(Debug, Clone, Default)]
pub struct BradtkeLearning {
    /// Largest `|mean K̂_i − K*_i| / SE_i` over the gain's components (SE = the replicas'
    /// standard deviation / √replicas): the tolerance is the estimator's own spread.
    pub max_z: f64,
    /// `‖mean K̂ − K*‖ / ‖K*‖`.
    pub mean_rel_error: f64,
    /// The replicas' spread `‖sd K̂‖ / ‖K*‖` (per-component standard deviations).
    pub rel_spread: f64,
    /// The median over replicas of `‖K̂ − K*‖ / ‖K*‖`.
    pub median_rel_error: f64,
    /// Policy-iteration steps per replica (the largest).
    pub iterations: usize,
    /// Replicas.
    pub replicas: usize,
    /// Per iteration, the median over replicas of `‖K_i − K*‖ / ‖K*‖`.
    pub curve: Curve,
}

impl BradtkeLearning {
    /// The pass rule of `sec4.bradtke_learning`.
    pub fn pass(&self) -> bool {
        self.max_z <= MAX_Z && self.mean_rel_error <= BRADTKE_MEAN_TOLERANCE
    }
}

/// Bradtke's Q-learning on the cart-pole's linear model (its LQR) with transition noise of
/// [`BRADTKE_NOISE_SD`] (the noise leaves the optimal gain unchanged; LSTD-Q's instrumental
/// variables keep the estimate consistent): [`BRADTKE_REPLICAS`] replicas from
/// `K*·(1.3, 0.7, 1.3, 1.3)`, [`BRADTKE_ITERATIONS`] policy-iteration steps of
/// [`BRADTKE_SAMPLES`] samples each, their final gains against `K*` in units of the
/// replicas' standard error.
pub fn bradtke_learning(seed: u64, fault: Fault) -> Result<BradtkeLearning, String> {
    let cp = CartPoleLinear::peters2003();
    let k_star = cp.lqr().optimal().map_err(err)?.k.into_vec();
    let b_scale = if fault == Fault::WrongSampledDynamics { WRONG_B_SCALE } else { 1.0 };
    let system = lqr_variant(cp.lqr(), b_scale, BRADTKE_NOISE_SD)?;
    let k0: Vec<f64> = k_star.iter().zip([1.3, 0.7, 1.3, 1.3]).map(|(k, f)| k * f).collect();
    let params = BradtkeParams {
        sigma_explore: 1.0,
        samples_per_iteration: BRADTKE_SAMPLES,
        rollout_length: 100,
        feature_scales: Some(vec![0.1, 0.1, 0.1, 0.1, 1.0]),
        ..BradtkeParams::default()
    };
    let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    let k_norm = norm(&k_star);
    let rel = |k: &[f64]| {
        let d: Vec<f64> = k.iter().zip(&k_star).map(|(a, b)| a - b).collect();
        norm(&d) / k_norm
    };
    let runs: Vec<(Vec<f64>, Vec<Vec<f64>>)> = (0..BRADTKE_REPLICAS)
        .into_par_iter()
        .map(|r| -> Result<_, String> {
            let mut learner = BradtkeLearner::new(params.clone(), &system, &k0).map_err(err)?;
            let mut history = Vec::new();
            // a replica that fails (diverges, or ends on an unstable gain) fails the study
            let _ended = Executor::new(Budget::updates(BRADTKE_ITERATIONS))
                .observe_every(1, |_: &BradtkeLearner, it: &BradtkeIteration| {
                    history.push(it.gain.clone());
                    true
                })
                .run(&mut learner, &system, &mut rng_for(seed, "sec4-bradtke-learning", r as u64))
                .into_result()
                .map_err(err)?;
            Ok((learner.gain().to_vec(), history))
        })
        .collect::<Result<_, _>>()?;
    let r = runs.len() as f64;
    let mut out = BradtkeLearning { replicas: runs.len(), ..BradtkeLearning::default() };
    let mut mean = vec![0.0; k_star.len()];
    let mut sd = vec![0.0; k_star.len()];
    for (i, (m, s)) in mean.iter_mut().zip(&mut sd).enumerate() {
        *m = runs.iter().map(|(k, _)| k[i]).sum::<f64>() / r;
        *s = (runs.iter().map(|(k, _)| (k[i] - *m).powi(2)).sum::<f64>() / (r - 1.0)).sqrt();
        let err = (*m - k_star[i]).abs();
        let z = if err == 0.0 { 0.0 } else { err / (*s / r.sqrt()) };
        out.max_z = out.max_z.max(z);
    }
    out.mean_rel_error = rel(&mean);
    out.rel_spread = norm(&sd) / k_norm;
    let mut finals: Vec<f64> = runs.iter().map(|(k, _)| rel(k)).collect();
    finals.sort_by(f64::total_cmp);
    out.median_rel_error = finals[finals.len() / 2];
    out.iterations = runs.iter().map(|(_, h)| h.len()).max().unwrap_or(0);
    out.curve = (0..out.iterations)
        .map(|i| {
            let mut e: Vec<f64> = runs.iter().filter_map(|(_, h)| h.get(i).map(|k| rel(k))).collect();
            e.sort_by(f64::total_cmp);
            ((i + 1) as f64, e[e.len() / 2])
        })
        .collect();
    Ok(out)
}

fn j_norm_of<P: Policy>(mdp: &DiscreteMdp, policy: &P) -> Result<f64, String> {
    let (n, m) = (mdp.n_states(), mdp.n_actions());
    Ok(mdp.evaluate(&policy_table(policy, n, m).map_err(err)?).map_err(err)?.j_norm)
}

/// Learning curves `(steps, J_norm)` of the three tabular learners on one GARNET; the
/// learners sample [`sampled_mdp`] (the GARNET, or its injected fault), the oracle
/// evaluates their policies on the GARNET itself.
fn tabular_learning(seed: u64, fault: Fault) -> Result<(f64, [Curve; 3]), String> {
    let mdp =
        DiscreteMdp::garnet(8, 3, 3, 0.9, &mut rng_for(seed, "sec4-garnet-learning", 0)).map_err(err)?;
    let sampled = sampled_mdp(&mdp, fault)?;
    let (n, m) = (mdp.n_states(), mdp.n_actions());
    let j_star = mdp.optimal().map_err(err)?.j_norm;
    let total: u64 = 300_000;
    let chunk: u64 = 5_000;
    let r_max = mdp.rewards().iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let v0 = r_max / (1.0 - mdp.discount());
    let decay =
        |initial: f64, tau: f64, power: f64, floor: f64| Schedule::Decaying { initial, tau, power, floor };

    // Sutton's actor-critic: tabular Gibbs actor, TD(0) critic (optimistic start)
    let ac_cfg = ActorCriticParams {
        actor_step: decay(0.1, 1e4, 0.6, 0.0),
        critic_step: decay(0.5, 1e4, 0.6, 0.0),
        restart_probability: 1.0 - mdp.discount(),
        ..ActorCriticParams::default()
    };
    let mut ac =
        ActorCritic::new(ac_cfg, &sampled, GibbsTabular::uniform(n, m).map_err(err)?).map_err(err)?;
    ac.set_values(&vec![v0; n]).map_err(err)?;
    let mut rng = rng_for(seed, "sec4-actor-critic", 0);
    let mut ac_curve = vec![(0.0, j_norm_of(&mdp, ac.policy())?)];
    // ε-soft SARSA with an annealed temperature
    let sarsa_cfg = SarsaParams {
        step: decay(0.5, 1e4, 0.6, 0.0),
        temperature: decay(1.0, 2e3, 1.0, 0.002),
        restart_probability: 1.0 - mdp.discount(),
        ..SarsaParams::default()
    };
    let mut sarsa = Sarsa::with_q(sarsa_cfg, &sampled, &vec![v0; n * m]).map_err(err)?;
    let mut rng_s = rng_for(seed, "sec4-sarsa", 0);
    let mut sarsa_curve = vec![(0.0, j_norm_of(&mdp, sarsa.policy())?)];
    let mut t = 0;
    while t < total {
        t += chunk;
        // chunks of the one executor; a chunk that ends early is a failure here
        for (summary, name) in [
            (nac_algo::run(&mut ac, &sampled, &mut rng, Budget::steps(t as usize)), "actor-critic"),
            (nac_algo::run(&mut sarsa, &sampled, &mut rng_s, Budget::steps(t as usize)), "SARSA"),
        ] {
            if summary.reason != Termination::StepBudget {
                return Err(format!("sec4: {name} on the GARNET ended with {:?}", summary.reason));
            }
        }
        ac_curve.push((t as f64, j_norm_of(&mdp, ac.policy())?));
        sarsa_curve.push((t as f64, j_norm_of(&mdp, sarsa.policy())?));
    }
    // NAC: LSTD-Q over one-hot value features and the Gibbs scores, minimum-norm solve
    // (the tabular softmax makes A singular, one null direction per state)
    let config = NacParams {
        beta: 0.0,
        solver: CriticSolver::MinNorm { rcond: 1e-10 },
        convergence: ConvergenceTest::Every { n: 2_000 },
        rebuild_every: 0,
        max_state_norm: 1e9,
        ..NacParams::fixed(0.5)
    };
    let mut nac = Nac::new(
        config,
        &sampled,
        GibbsTabular::uniform(n, m).map_err(err)?,
        OneHotBasis::new(n).map_err(err)?,
    )
    .map_err(err)?;
    let mut nac_curve = vec![(0.0, j_norm_of(&mdp, nac.policy())?)];
    let mut evals = Vec::new();
    let summary = Executor::new(Budget::steps(total as usize))
        .observe_every(1, |l: &Nac<GibbsTabular, OneHotBasis>, d: &NacUpdate| {
            evals.push((d.step as f64, j_norm_of(&mdp, l.policy())));
            true
        })
        .run(&mut nac, &sampled, &mut rng_for(seed, "sec4-nac", 0));
    for (s, j) in evals {
        nac_curve.push((s, j?));
    }
    if summary.reason != Termination::StepBudget {
        return Err(format!("sec4: NAC on the GARNET ended with {:?}", summary.reason));
    }
    Ok((j_star, [ac_curve, sarsa_curve, nac_curve]))
}

/// The largest final relative return gap `(J* − J)/|J*|` of the actor-critic's learned
/// policy `sec4.actor_critic` allows.
pub const ACTOR_CRITIC_GAP: f64 = 0.02;

/// The final relative return gaps `(J* − J)/|J*|` of the three learners' curves.
fn final_gaps(j_star: f64, curves: &[Curve; 3]) -> [f64; 3] {
    curves.each_ref().map(|c| c.last().map_or(f64::NAN, |&(_, j)| (j_star - j) / j_star.abs()))
}

/// The parameters of Section 4.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Sec4Params {
    /// The quick run's sizes: 2 GARNETs of 8 000 samples per replica and 5 random systems
    /// (instead of 4, 20 000 and 40).
    pub quick: bool,
    /// The master seed.
    pub seed: u64,
}

/// Runs Section 4.
pub fn run(params: &Sec4Params) -> Result<ExperimentOutput, String> {
    let Sec4Params { quick, seed } = *params;
    let mut files = Files::new();
    let mut step_csv = Csv::new(&["system", "sigma", "relative_diff"]);
    let step_diff = bradtke_step(seed, quick, Fault::None, &mut step_csv)?;
    if step_csv.is_empty() {
        return Err("sec4: the Bradtke comparison checked no system".into());
    }
    files.csv("sec4/bradtke_step.csv", &step_csv);
    let bl = bradtke_learning(seed, Fault::None)?;
    let mut gcsv = Csv::new(&["iteration", "median_relative_gain_error"]);
    for &(i, e) in &bl.curve {
        gcsv.row(&[fmt_num(i), fmt_num(e)]);
    }
    let figure = Figure::lines(
        PlotSpec {
            title: "Bradtke's Q-learning on the noisy cart-pole (median of the replicas)",
            x_label: "policy-iteration step",
            y_label: "‖K − K*‖ / ‖K*‖",
            x_scale: Scale::Linear,
            y_scale: Scale::Log,
        },
        vec![Series {
            name: "Bradtke (LSTD on quadratic Q features)".into(),
            points: bl.curve.clone(),
            color: 0,
        }],
    );
    files.figure("sec4/bradtke_learning", &figure, Some(&gcsv))?;
    let ng = tabular_check(seed, quick, Fault::None)?;
    let (j_star, curves) = tabular_learning(seed, Fault::None)?;
    let names = ["Sutton's actor-critic", "epsilon-soft SARSA", "NAC (LSTD-Q, min-norm)"];
    let mut lcsv = Csv::new(&["method", "steps", "J_norm", "relative_gap"]);
    let mut series = Vec::new();
    for (i, (name, c)) in names.iter().zip(&curves).enumerate() {
        for &(s, j) in c {
            lcsv.row(&[name.to_string(), fmt_num(s), fmt_num(j), fmt_num((j_star - j) / j_star.abs())]);
        }
        let pts = c.iter().map(|&(s, j)| (s.max(1.0), ((j_star - j) / j_star.abs()).max(1e-6))).collect();
        series.push(Series { name: name.to_string(), points: pts, color: i });
    }
    let gaps = final_gaps(j_star, &curves);
    let figure = Figure::lines(
        PlotSpec {
            title: "GARNET(8 states, 3 actions): relative return gap of the learned policy",
            x_label: "environment steps",
            y_label: "(J* − J)/|J*| (normalized return)",
            x_scale: Scale::Log,
            y_scale: Scale::Log,
        },
        series,
    );
    files.figure("sec4/tabular_learning", &figure, Some(&lcsv))?;
    let claims = vec![
        Claim {
            id: "sec4.bradtke_step".into(),
            description: "Section 4.2 from samples: one NAC step k + alpha w_k with the sampled LSTD-Q natural gradient \
                          and alpha = 1/(2 sigma^2 h) compared with the greedy gain BradtkeLearner computes from its own \
                          sampled Q-function, same policy, on the cart-pole and random single-input LQRs"
                .into(),
            target: format!("max relative difference <= {BRADTKE_TOLERANCE:e}"),
            measured: json!({ "max_rel_diff": step_diff, "systems": step_csv.len() }),
            pass: step_diff <= BRADTKE_TOLERANCE,
            kind: ClaimKind::Paper,
        },
        Claim {
            id: "sec4.bradtke_learning".into(),
            description: format!(
                "Bradtke's Q-learning from noisy samples (transition noise sd {BRADTKE_NOISE_SD} on the cart-pole's \
                 linear model), {BRADTKE_REPLICAS} replicas, compared with the Riccati gain of the cart-pole \
                 (discounted DARE) in standard errors of the replicas' mean"
            ),
            target: format!(
                "max over gain components |mean K - K*| / SE <= {MAX_Z} (SE = replica spread / sqrt {BRADTKE_REPLICAS}), \
                 and ||mean K - K*|| / ||K*|| <= {BRADTKE_MEAN_TOLERANCE:e}"
            ),
            measured: json!({ "max_z": bl.max_z, "mean_rel_error": bl.mean_rel_error, "rel_spread": bl.rel_spread,
                              "median_rel_error": bl.median_rel_error, "iterations": bl.iterations,
                              "replicas": bl.replicas }),
            pass: bl.pass(),
            kind: ClaimKind::Paper,
        },
        Claim {
            id: "sec4.natural_gradient".into(),
            description: "Section 4.1 from samples: on random GARNETs, the natural gradient of the tabular Gibbs policy \
                          estimated by NAC's LSTD-Q critic, and the mean TD error per (s, a) of Sutton's actor-critic, \
                          each compared (modulo a per-state constant) with the advantage the discrete oracle computes by \
                          its Bellman solve, in Monte Carlo standard errors over replicas; and the oracle's grad J_norm \
                          (policy-gradient theorem) compared with central finite differences of its J_norm"
                .into(),
            target: format!("max |mean - exact| / SE <= {MAX_Z} for both estimators, finite-difference rel. error <= {FD_TOLERANCE:e}"),
            measured: json!({ "nac": ng.nac.json(), "actor_critic": ng.actor_critic.json(),
                              "fd_rel_error": ng.fd_rel_error, "garnets": ng.garnets, "replicas": ng.replicas,
                              "samples_per_replica": ng.samples }),
            pass: ng.pass(),
            kind: ClaimKind::Paper,
        },
        Claim {
            id: "sec4.actor_critic".into(),
            description: "The return of the policy Sutton's actor-critic learns (oracle evaluation) compared with the \
                          optimum J* (policy iteration) on a GARNET(8, 3)"
                .into(),
            target: format!("final_return_gap <= {ACTOR_CRITIC_GAP}"),
            measured: json!({ "final_return_gap": gaps[0], "sarsa_return_gap": gaps[1], "nac_return_gap": gaps[2] }),
            pass: gaps[0] <= ACTOR_CRITIC_GAP,
            kind: ClaimKind::Paper,
        },
    ];
    let report = format!(
        "![Bradtke](bradtke_learning.svg)\n\n![tabular](tabular_learning.svg)\n\n\
         Sampled NAC step vs Bradtke's greedy gain from its own sampled Q: max relative difference {step_diff:.2e} \
         over {} systems. Bradtke's Q-learning from noisy samples ({} replicas, {} policy-iteration steps): the replicas' mean gain \
         {:.2e} from K* (relative; max z {:.2}), spread {:.2e}, median replica error {:.2e}. Section 4.1 on {} GARNETs, {} replicas of {} samples: NAC's LSTD-Q w vs the oracle's advantage \
         (mod per-state constant) max error {:.2e} (SE {:.1e}, max z {:.2}); the actor-critic's mean TD error max \
         error {:.2e} (SE {:.1e}, max z {:.2}); the advantages reach {:.2}. Oracle gradient vs finite differences: \
         {:.1e}. Final relative return gaps: actor-critic {:.4}, SARSA {:.4}, NAC {:.4}.",
        step_csv.len(),
        bl.replicas,
        bl.iterations,
        bl.mean_rel_error,
        bl.max_z,
        bl.rel_spread,
        bl.median_rel_error,
        ng.garnets,
        ng.replicas,
        ng.samples,
        ng.nac.max_abs_error,
        ng.nac.se_at_max,
        ng.nac.max_z,
        ng.actor_critic.max_abs_error,
        ng.actor_critic.se_at_max,
        ng.actor_critic.max_z,
        ng.nac.max_abs_exact,
        ng.fd_rel_error,
        gaps[0],
        gaps[1],
        gaps[2]
    );
    Ok(ExperimentOutput {
        experiment: Experiment::Sec4,
        claims,
        files,
        settings: json!({
            "bradtke": { "sigma_explore": 1.0, "samples_per_iteration": BRADTKE_SAMPLES,
                         "start": "K*(1.3, 0.7, 1.3, 1.3)", "noise_sd": BRADTKE_NOISE_SD,
                         "replicas": BRADTKE_REPLICAS, "policy_iterations": BRADTKE_ITERATIONS },
            "garnet": { "states": 8, "actions": 3, "branching": 3, "gamma": 0.9, "steps": 300_000 },
            "actor_critic": "alpha1 = 0.1/(1+t/1e4)^0.6, alpha2 = 0.5/(1+t/1e4)^0.6, restart 1-gamma, V0 = max R/(1-gamma)",
            "sarsa": "alpha = 0.5/(1+t/1e4)^0.6, temperature 1/(1+t/2e3) floored at 0.002, Q0 = max R/(1-gamma)",
            "nac": "alpha 0.5, beta 0, lambda 0, actor step every 2000 samples, min-norm LSTD-Q (rcond 1e-10)",
        }),
        report,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The Section 4.1 check passes as reported and fails when the exact advantage is wrong
    /// (scaled by 1.25) or the tabular oracle uses a wrong γ.
    #[test]
    fn section_4_1_fails_on_a_wrong_advantage_or_gamma() {
        let good = tabular_check(2003, true, Fault::None).unwrap();
        assert!(good.pass(), "{good:?}");
        let wrong_a = tabular_check(2003, true, Fault::WrongAdvantage).unwrap();
        assert!(!wrong_a.pass(), "a wrong advantage passed: {wrong_a:?}");
        // both the sampled comparison and the finite differences catch it
        assert!(wrong_a.nac.max_z > MAX_Z && wrong_a.actor_critic.max_z > MAX_Z, "{wrong_a:?}");
        assert!(wrong_a.fd_rel_error > FD_TOLERANCE, "{wrong_a:?}");
        let wrong_g = tabular_check(2003, true, Fault::WrongGamma).unwrap();
        assert!(!wrong_g.pass(), "a wrong gamma passed: {wrong_g:?}");
        assert!(wrong_g.nac.max_z > MAX_Z && wrong_g.actor_critic.max_z > MAX_Z, "{wrong_g:?}");
    }

    /// The Section 4.1 check fails when the sampled side is wrong: the learners sample
    /// negated rewards (the oracle, and so the finite-difference check, are untouched).
    #[test]
    fn section_4_1_fails_on_wrong_samples() {
        let bad = tabular_check(2003, true, Fault::NegatedSampledRewards).unwrap();
        assert!(!bad.pass(), "negated sampled rewards passed: {bad:?}");
        assert!(bad.nac.max_z > MAX_Z && bad.actor_critic.max_z > MAX_Z, "{bad:?}");
        assert!(bad.fd_rel_error <= FD_TOLERANCE, "{bad:?}");
    }

    /// The Section 4.2 check passes as reported and fails when Bradtke's greedy gain is off
    /// by 1%, or when NAC's samples come from a system whose `B` is off by 5%.
    #[test]
    fn section_4_2_fails_on_a_wrong_greedy_gain_or_wrong_samples() {
        let mut csv = Csv::new(&["system", "sigma", "relative_diff"]);
        let good = bradtke_step(2003, true, Fault::None, &mut csv).unwrap();
        assert!(good <= BRADTKE_TOLERANCE, "{good:e}");
        let bad = bradtke_step(2003, true, Fault::WrongGreedyGain, &mut csv).unwrap();
        assert!(bad > BRADTKE_TOLERANCE, "a wrong greedy gain passed: {bad:e}");
        let bad = bradtke_step(2003, true, Fault::WrongSampledDynamics, &mut csv).unwrap();
        assert!(bad > BRADTKE_TOLERANCE, "NAC sampling the wrong system passed: {bad:e}");
    }

    /// Bradtke's Q-learning from noisy samples passes within its replicas' spread (which is
    /// not zero: the samples are noisy), and fails when it samples the wrong system.
    #[test]
    fn bradtke_learning_passes_within_its_spread_and_fails_on_wrong_samples() {
        let good = bradtke_learning(2003, Fault::None).unwrap();
        eprintln!("{good:?}");
        assert!(good.pass(), "{good:?}");
        // noise-free, the replicas agree to rounding (spread 2e-11): this one is a statistic
        assert!(good.rel_spread > 1e-4 && good.median_rel_error > 1e-4, "noise-free in effect: {good:?}");
        let bad = bradtke_learning(2003, Fault::WrongSampledDynamics).unwrap();
        eprintln!("{bad:?}");
        assert!(!bad.pass() && bad.max_z > MAX_Z, "Bradtke sampling the wrong system passed: {bad:?}");
    }

    /// The actor-critic's learned policy passes the return-gap rule, and fails it when the
    /// learner samples negated rewards.
    #[test]
    fn actor_critic_fails_on_wrong_samples() {
        let bad = tabular_learning(2003, Fault::NegatedSampledRewards).unwrap();
        let gaps = final_gaps(bad.0, &bad.1);
        assert!(gaps[0] > ACTOR_CRITIC_GAP, "an actor-critic learning from negated rewards passed: {gaps:?}");
        let good = tabular_learning(2003, Fault::None).unwrap();
        let gaps = final_gaps(good.0, &good.1);
        assert!(gaps[0] <= ACTOR_CRITIC_GAP, "{gaps:?}");
    }
}
