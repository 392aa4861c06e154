//! The workloads of `cargo xtask bench` (`docs/performance.md`): each is set up by `new` and
//! run by `run`, so the command times exactly the run (the clock, the repeats and the report
//! stay with the command). [`nac_workload`] is also the learner of the [`crate::drift`] study.

use nac_algo::convergence::ConvergenceTest;
use nac_algo::lstd_q::{CriticSolver, LstdQ, LstdQConfig, Next};
use nac_algo::{Nac, NacParams};
use nac_env::{CartPoleLinear, Environment, ReachParams};
use nac_motor::{Gains, PrimitiveEpisode};
use nac_policy::{DmpParams, LinearGaussian, QuadraticBasis, SigmaParam};
use rand::RngExt;
use rand_pcg::Pcg64;
use std::hint::black_box;

/// The initial gain of the NAC workload, `K* ∘ K0_FACTORS` (the one of nac.rs's cart-pole test).
pub const K0_FACTORS: [f64; 4] = [1.3, 0.8, 1.2, 0.7];
/// The initial σ of the NAC workload.
pub const SIGMA0: f64 = 0.7;

/// The NAC workload: `peters2003` with transition noise `noise_sd`, the Fig. 2 learner from
/// `K = K*·K0_FACTORS`, `σ = SIGMA0` with the critic `solver` (`α = 30`, `β = 0`, NC-2008's
/// test after 200 samples, or 2 000 with noise), and the LU rebuild every `rebuild_every`
/// samples (`None`: the default of `NacParams`).
pub fn nac_workload(
    noise_sd: f64,
    solver: CriticSolver,
    rebuild_every: Option<usize>,
) -> Result<(CartPoleLinear, Nac<LinearGaussian, QuadraticBasis>), String> {
    let env = CartPoleLinear::peters2003().with_noise_sd(noise_sd).map_err(|e| e.to_string())?;
    let k_star = env.lqr().optimal().map_err(|e| e.to_string())?.k;
    let k0: Vec<f64> = k_star.as_slice().iter().zip(K0_FACTORS).map(|(k, f)| k * f).collect();
    let policy =
        LinearGaussian::new(4, 1, &k0, &[SIGMA0], SigmaParam::nc2008()).map_err(|e| e.to_string())?;
    let basis = QuadraticBasis::new(4, 0.1).map_err(|e| e.to_string())?;
    let defaults = NacParams::fixed(30.0);
    let config = NacParams {
        beta: 0.0,
        solver,
        // with noise the critic needs ≈2 000 samples per update (reproduction spec)
        convergence: ConvergenceTest::nc2008(if noise_sd > 0.0 { 2000 } else { 200 }),
        rebuild_every: rebuild_every.unwrap_or(defaults.rebuild_every),
        ..defaults
    };
    let nac = Nac::new(config, &env, policy, basis).map_err(|e| e.to_string())?;
    Ok((env, nac))
}

/// The environment workload: `peters2003` with noise sd 0.001 stepped under `u = K*x`,
/// resetting on truncation.
pub struct EnvWorkload {
    env: CartPoleLinear,
    k: Vec<f64>,
    rng: Pcg64,
    x: [f64; 4],
}

impl EnvWorkload {
    /// The environment at its first state.
    pub fn new() -> Result<Self, String> {
        let env = CartPoleLinear::peters2003().with_noise_sd(0.001).map_err(|e| e.to_string())?;
        let k = env.lqr().optimal().map_err(|e| e.to_string())?.k.into_vec();
        let mut rng = Pcg64::new(60, 1);
        let mut x = [0.0; 4];
        env.reset(&mut rng, &mut x);
        Ok(Self { env, k, rng, x })
    }

    /// `steps` environment steps; returns the summed reward.
    pub fn run(&mut self, steps: usize) -> f64 {
        let (env, k, rng) = (&self.env, &self.k, &mut self.rng);
        let (mut x, mut x_next, mut u) = (self.x, [0.0; 4], [0.0; 1]);
        let mut total = 0.0;
        for _ in 0..steps {
            u[0] = k[0] * x[0] + k[1] * x[1] + k[2] * x[2] + k[3] * x[3];
            let st = env.step(&x, &u, rng, &mut x_next);
            total += st.reward;
            if st.truncated || st.terminated {
                env.reset(rng, &mut x);
            } else {
                std::mem::swap(&mut x, &mut x_next);
            }
        }
        self.x = x;
        black_box(total)
    }
}

/// The arm workload: whole deterministic reaching episodes of `N` links
/// (`ReachParams::reaching(N)`, `DmpParams::with_basis(10)`, the default gains) at one θ drawn
/// from `U(−0.2, 0.2)` (seed `(N, 9)`).
pub struct ArmWorkload {
    episode: PrimitiveEpisode,
    theta: Vec<f64>,
}

impl ArmWorkload {
    /// The episode of `n` links and its θ (one episode is run to check it).
    pub fn new(n: usize) -> Result<Self, String> {
        let episode =
            PrimitiveEpisode::new(ReachParams::reaching(n), DmpParams::with_basis(10), Gains::default())
                .map_err(|e| e.to_string())?;
        let mut rng = Pcg64::new(n as u128, 9);
        let theta: Vec<f64> = (0..episode.num_params()).map(|_| rng.random_range(-0.2..0.2)).collect();
        episode.evaluate(&theta).map_err(|e| format!("the arm benchmark's episode at N = {n}: {e}"))?;
        Ok(Self { episode, theta })
    }

    /// Control steps of one episode.
    pub const STEPS_PER_EPISODE: usize = 100;

    /// `episodes` episodes; returns the summed return.
    pub fn run(&self, episodes: usize) -> Result<f64, String> {
        let mut total = 0.0;
        for _ in 0..episodes {
            total += self.episode.evaluate(black_box(&self.theta)).map_err(|e| e.to_string())?.ret;
        }
        Ok(black_box(total))
    }
}

/// Transitions in the critic workload's pool of random features.
pub const POOL: usize = 64;

/// `(φ(x), ψ(x, u), φ(x'), r)` of one random transition of the critic workload.
type Transition = (Vec<f64>, Vec<f64>, Vec<f64>, f64);

/// The critic workload: the recursive critic (Sherman–Morrison) at dimension `d` (`d/2`
/// value and `d/2` compatible features), fed a pool of [`POOL`] random transitions drawn
/// once from `U(−1, 1)` and cycled.
pub struct CriticWorkload {
    critic: LstdQ,
    pool: Vec<Transition>,
    next: usize,
}

impl CriticWorkload {
    /// The critic of dimension `d` and its pool.
    pub fn new(d: usize) -> Result<Self, String> {
        let (nv, nw) = (d / 2, d - d / 2);
        let cfg = LstdQConfig { gamma: 0.95, lambda: 0.0, solver: CriticSolver::Recursive { delta: 1e-3 } };
        let critic = LstdQ::new(nv, nw, cfg).map_err(|e| e.to_string())?;
        let mut rng = Pcg64::new(d as u128, 3);
        let mut draw = |len: usize| -> Vec<f64> { (0..len).map(|_| rng.random_range(-1.0..1.0)).collect() };
        let pool: Vec<Transition> = (0..POOL).map(|_| (draw(nv), draw(nw), draw(nv), draw(1)[0])).collect();
        Ok(Self { critic, pool, next: 0 })
    }

    /// `updates` observe + solve pairs; returns how many failed (an error of either).
    pub fn run(&mut self, updates: usize) -> usize {
        let mut failures = 0usize;
        for _ in 0..updates {
            let (phi, psi, phi_next, r) = &self.pool[self.next % POOL];
            self.next += 1;
            if self.critic.observe(phi, psi, *r, Next::Continue(phi_next)).is_err()
                || self.critic.solve().is_err()
            {
                failures += 1;
            }
        }
        black_box(self.critic.solution());
        failures
    }
}
