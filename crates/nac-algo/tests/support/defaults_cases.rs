//! The systems on which `NacParams::default()` is checked, shared by the CI test
//! `tests/defaults.rs` and the study `examples/defaults_study.rs` (which includes this file by
//! path), and the one training function both use.
//!
//! Random systems (`random_lqr`): `n ∈ {2, 3, 4}` states, `m ∈ {1, 2}` inputs,
//!
//! * `A` with i.i.d. `N(0, 1)` entries, rescaled to a spectral radius `ρ(A) ~ U(0.5, 0.95)`,
//!   so the open loop is stable and `K = 0` is a valid start;
//! * `B` with i.i.d. `N(0, 1)` entries;
//! * `Q = I`, `R = 0.1·I + CCᵀ` with `C` i.i.d. `U(−0.5, 0.5)` (symmetric positive definite,
//!   eigenvalues about 0.1 to 1);
//! * `γ ~ U(0.9, 0.99)`;
//! * noise-free transitions, start `x₀ ~ N(0, I)`;
//! * a draw whose open-loop cost is already within 1% of the optimum (nothing to learn) or
//!   whose Riccati equation fails is redrawn.
//!
//! The initial policy is the one a user writes without knowing the system: `K = 0`, `σ = 1`
//! on every input. The cart-pole starts as its shipped config (`docs/configs/nac-cartpole.toml`):
//! `K = K*·(1 + U(−0.5, 0.5))` per entry, redrawn until discounted-stable, `σ₀ ~ U(0.5, 1)`.

#![allow(dead_code)]

use nac_algo::prelude::*;
use nac_env::prelude::*;
use nac_policy::prelude::*;
use rand::RngExt;
use rand_distr::{Distribution, StandardNormal};

/// The step budget of the requirement.
pub const STEPS: usize = 50_000;

/// The target: `(J* − J(K, 0)) / |J*| ≤ 1%`.
pub const TARGET_GAP: f64 = 0.01;

/// One system with its initial policy.
#[derive(Clone, Debug)]
pub struct Case {
    pub name: String,
    pub lqr: Lqr,
    /// `Some` for the cart-pole (trained on the truncating environment, judged on its LQR).
    pub cartpole: Option<CartPoleLinear>,
    pub k0: Vec<f64>,
    pub sigma0: Vec<f64>,
}

fn normal<R: RngExt + ?Sized>(rng: &mut R) -> f64 {
    StandardNormal.sample(rng)
}

/// One random stable LQR of `n` states and `m` inputs (see the module documentation).
pub fn random_lqr(rng: &mut Pcg64, n: usize, m: usize) -> Lqr {
    loop {
        let a = Matrix::from_row_major(n, n, (0..n * n).map(|_| normal(rng)).collect()).unwrap();
        let b = Matrix::from_row_major(n, m, (0..n * m).map(|_| normal(rng)).collect()).unwrap();
        let c =
            Matrix::from_row_major(m, m, (0..m * m).map(|_| rng.random_range(-0.5..0.5)).collect()).unwrap();
        let r = Matrix::identity(m).scaled(0.1).add(&c.matmul(&c.transpose()).unwrap()).unwrap();
        let r = r.add(&r.transpose()).unwrap().scaled(0.5);
        let gamma = rng.random_range(0.9..0.99);
        let rho_target = rng.random_range(0.5..0.95);
        let Ok(rho) = nac_linalg::spectral_radius(&a) else { continue };
        if rho.is_nan() || rho <= 1e-6 {
            continue;
        }
        let mut p = LqrParams::new(a.scaled(rho_target / rho), b, Matrix::identity(n), r, gamma);
        p.s0 = Some(Matrix::identity(n));
        let Ok(lqr) = Lqr::new(p) else { continue };
        let Ok(opt) = lqr.optimal() else { continue };
        let j0 = lqr.expected_return(&Matrix::zeros(m, n), &vec![0.0; m]).unwrap();
        if (opt.j - j0) / opt.j.abs() <= TARGET_GAP {
            continue;
        }
        return lqr;
    }
}

/// `count` random systems from `seed`, cycling through `(n, m)` in
/// `(2,1), (2,2), (3,1), (3,2), (4,1), (4,2)`, each starting at `K = 0`, `σ = 1`.
pub fn random_cases(seed: u64, count: usize) -> Vec<Case> {
    let mut rng = Pcg64::new(seed as u128, 0xdef);
    let dims = [(2, 1), (2, 2), (3, 1), (3, 2), (4, 1), (4, 2)];
    (0..count)
        .map(|i| {
            let (n, m) = dims[i % dims.len()];
            let lqr = random_lqr(&mut rng, n, m);
            Case {
                name: format!("lqr{i:02} n={n} m={m} γ={:.3}", lqr.gamma()),
                lqr,
                cartpole: None,
                k0: vec![0.0; m * n],
                sigma0: vec![1.0; m],
            }
        })
        .collect()
}

/// `count` cart-pole starts drawn as the shipped config draws them.
pub fn cartpole_cases(seed: u64, count: usize) -> Vec<Case> {
    let cp = CartPoleLinear::peters2003();
    let lqr = cp.lqr().clone();
    let k_star = lqr.optimal().unwrap().k;
    let mut rng = Pcg64::new(seed as u128, 0xca7);
    (0..count)
        .map(|i| {
            let k0 = loop {
                let k: Vec<f64> =
                    k_star.as_slice().iter().map(|k| k * (1.0 + rng.random_range(-0.5..0.5))).collect();
                if lqr.scaled_radius(&Matrix::from_row_major(1, 4, k.clone()).unwrap()).unwrap() < 1.0 {
                    break k;
                }
            };
            let sigma0 = vec![rng.random_range(0.5..1.0)];
            Case { name: format!("cartpole{i}"), lqr: lqr.clone(), cartpole: Some(cp.clone()), k0, sigma0 }
        })
        .collect()
}

/// What a training run reached.
#[derive(Clone, Debug)]
pub struct Outcome {
    /// `(J* − J(K, 0)) / |J*|` at the end (`+∞` for an unstable gain).
    pub gap: f64,
    /// The smallest gap after any update (the best policy the run passed through; it differs
    /// from `gap` when the run reached the goal and then left it).
    pub best_gap: f64,
    /// The executor's verdict on the final policy (`RunSummary::final_policy_stable`).
    pub final_stable: Option<bool>,
    /// The same with the final σ.
    pub gap_sigma: f64,
    /// `(J* − J(K₀, 0)) / |J*|` at the start.
    pub gap0: f64,
    /// The first environment step at which an update put the gap at or below 1%.
    pub first_reach: Option<usize>,
    pub updates: usize,
    pub steps: usize,
    pub reason: Termination,
    pub final_sigma: Vec<f64>,
    /// Largest critic condition estimate seen at an update.
    pub max_condition: f64,
    /// Median `α` over the updates.
    pub median_alpha: f64,
    /// Updates whose step was projected.
    pub projected: usize,
}

/// `(J* − J(K, σ)) / |J*|`.
pub fn gap(lqr: &Lqr, j_star: f64, k: &[f64], sigma: &[f64]) -> f64 {
    let j =
        lqr.expected_return(&Matrix::from_row_major(lqr.m(), lqr.n(), k.to_vec()).unwrap(), sigma).unwrap();
    (j_star - j) / j_star.abs()
}

/// An environment whose rewards are negated: a learner that ascends its return then moves
/// the policy in the wrong direction (towards more cost), the study's second twin.
#[derive(Clone, Debug)]
pub struct Reversed<E>(pub E);

impl<E: Environment> Environment for Reversed<E> {
    fn state_dim(&self) -> usize {
        self.0.state_dim()
    }
    fn action_dim(&self) -> usize {
        self.0.action_dim()
    }
    fn discount(&self) -> f64 {
        self.0.discount()
    }
    fn reset<R: rand::Rng + ?Sized>(&self, rng: &mut R, x: &mut [f64]) {
        self.0.reset(rng, x)
    }
    fn step<R: rand::Rng + ?Sized>(&self, x: &[f64], u: &[f64], rng: &mut R, next: &mut [f64]) -> Step {
        let mut s = self.0.step(x, u, rng, next);
        s.reward = -s.reward;
        s
    }
    fn gain_radius(&self, gain: &[f64]) -> Option<f64> {
        self.0.gain_radius(gain)
    }
    fn state_scale(&self) -> Option<f64> {
        self.0.state_scale()
    }
}

/// How a study run is set up beyond `NacParams`.
#[derive(Clone, Copy, Debug)]
pub struct Setup {
    pub sigma_param: SigmaParam,
    /// `None`: the default basis of the environment (`default_quadratic_basis`, scale = the
    /// start distribution's RMS state: 1 for the random systems, 0.1 for the cart-pole).
    pub basis_scale: Option<f64>,
    pub steps: usize,
    /// Train on negated rewards (the wrong-direction twin).
    pub reversed: bool,
}

impl Setup {
    /// The defaults: `SigmaParam::nc2008()`, the environment's basis, [`STEPS`], true rewards.
    pub fn defaults() -> Self {
        Self { sigma_param: SigmaParam::nc2008(), basis_scale: None, steps: STEPS, reversed: false }
    }
}

/// Trains NAC with `params` on `case` from `LinearGaussian::new(n, m, k0, σ0, sigma_param)`
/// and the setup's basis for `steps` environment steps.
pub fn train(case: &Case, params: NacParams, setup: Setup, seed: u64) -> Outcome {
    let (n, m) = (case.lqr.n(), case.lqr.m());
    let policy = LinearGaussian::new(n, m, &case.k0, &case.sigma0, setup.sigma_param).unwrap();
    let mut rng = Pcg64::new(seed as u128, 0x5eed);
    let basis = |env: &dyn Fn() -> QuadraticBasis| match setup.basis_scale {
        Some(s) => QuadraticBasis::new(n, s).unwrap(),
        None => env(),
    };
    let steps = setup.steps;
    match (&case.cartpole, setup.reversed) {
        (Some(cp), false) => {
            let b = basis(&|| default_quadratic_basis(cp));
            train_on(cp, case, params, policy, b, steps, &mut rng)
        }
        (Some(cp), true) => {
            let b = basis(&|| default_quadratic_basis(cp));
            train_on(&Reversed(cp.clone()), case, params, policy, b, steps, &mut rng)
        }
        (None, false) => {
            let b = basis(&|| default_quadratic_basis(&case.lqr));
            train_on(&case.lqr, case, params, policy, b, steps, &mut rng)
        }
        (None, true) => {
            let b = basis(&|| default_quadratic_basis(&case.lqr));
            train_on(&Reversed(case.lqr.clone()), case, params, policy, b, steps, &mut rng)
        }
    }
}

fn train_on<E: Environment>(
    env: &E,
    case: &Case,
    params: NacParams,
    policy: LinearGaussian,
    basis: QuadraticBasis,
    steps: usize,
    rng: &mut Pcg64,
) -> Outcome {
    let lqr = &case.lqr;
    let m = lqr.m();
    let j_star = lqr.optimal().unwrap().j;
    let zeros = vec![0.0; m];
    let gap0 = gap(lqr, j_star, &case.k0, &zeros);
    let mut nac = Nac::new(params, env, policy, basis).unwrap();
    let mut first_reach = None;
    let mut best_gap = f64::INFINITY;
    let mut max_condition: f64 = 0.0;
    let mut alphas = Vec::new();
    let mut projected = 0;
    // the study's `--trace` sets this to print every update
    let trace = std::env::var_os("DEFAULTS_TRACE").is_some();
    let summary = Executor::new(Budget::steps(steps))
        .observe_every(1, |nac: &Nac<LinearGaussian, QuadraticBasis>, u: &NacUpdate| {
            let g = gap(lqr, j_star, nac.policy().gain(), &zeros);
            if trace {
                let p = nac.policy();
                eprintln!(
                    "  upd {:>4} step {:>6} gap {:>9.2e} α {:>9.3e} wFw {:>9.3e} |w| {:>9.3e} σ {:.3?} proj {} cos {:.6} cond {:.1e}",
                    u.update, u.step, g, u.alpha, u.w_fisher_w, u.w_norm,
                    (0..m).map(|i| p.sigma(i)).collect::<Vec<_>>(), u.projected, u.last_cosine, u.critic_condition
                );
            }
            best_gap = best_gap.min(g);
            if first_reach.is_none() && g <= TARGET_GAP {
                first_reach = Some(u.step);
            }
            max_condition = max_condition.max(u.critic_condition);
            alphas.push(u.alpha);
            projected += u.projected as usize;
            true
        })
        .run(&mut nac, env, rng);
    let p = nac.policy();
    let final_sigma: Vec<f64> = (0..m).map(|i| p.sigma(i)).collect();
    alphas.sort_by(f64::total_cmp);
    Outcome {
        gap: gap(lqr, j_star, p.gain(), &zeros),
        best_gap,
        final_stable: summary.final_policy_stable,
        gap_sigma: gap(lqr, j_star, p.gain(), &final_sigma),
        gap0,
        first_reach,
        updates: summary.updates,
        steps: summary.steps,
        reason: summary.reason,
        final_sigma,
        max_condition,
        median_alpha: alphas.get(alphas.len() / 2).copied().unwrap_or(f64::NAN),
        projected,
    }
}

/// Every case of the check: `random` random systems from `seed` and `cartpoles` cart-pole starts.
pub fn all_cases(seed: u64, random: usize, cartpoles: usize) -> Vec<Case> {
    let mut cases = random_cases(seed, random);
    cases.extend(cartpole_cases(seed, cartpoles));
    cases
}
