//! The program of `docs/guide.md`: train NAC on a system you wrote yourself.
//!
//! ```text
//! cargo run -p nac-algo --release --example guide
//! ```
//!
//! A damped point mass (a mass on a spring with friction, pushed by a force), written from
//! scratch as an [`Environment`], trained by the Natural Actor-Critic with the library's
//! defaults, and checked against the exact LQR oracle of the same system. The test
//! `crates/nac-algo/tests/guide.rs` runs [`train`] and checks its answer.

use nac_algo::prelude::*;
use nac_env::prelude::*;
use nac_policy::prelude::*;

// --- 1. The system ------------------------------------------------------------------------

/// A unit mass on a spring (stiffness 1) with friction (0.5), pushed by a force `u`,
/// integrated by Euler steps of `DT`: state `x = [position, velocity]`.
///
/// Reward `−(p² + 0.1 v² + 0.1 u²)`, discount 0.95, start uniform in `[−1, 1]²`. A state
/// that leaves the box `|p|, |v| ≤ 10` is a *truncation* (we stop watching; the system goes
/// on), never a *termination* (the task is not over).
#[derive(Debug, Clone, Copy)]
pub struct PointMass;

/// Euler step (s).
pub const DT: f64 = 0.1;
const STIFFNESS: f64 = 1.0;
const FRICTION: f64 = 0.5;
const VELOCITY_COST: f64 = 0.1;
const FORCE_COST: f64 = 0.1;
const GAMMA: f64 = 0.95;
const BOX: f64 = 10.0;

impl Environment for PointMass {
    fn state_dim(&self) -> usize {
        2
    }

    fn action_dim(&self) -> usize {
        1
    }

    fn discount(&self) -> f64 {
        GAMMA
    }

    fn reset<R: Rng + ?Sized>(&self, rng: &mut R, x: &mut [f64]) {
        // every random draw comes from the RNG passed in: runs are reproducible by seed
        for xi in x.iter_mut() {
            *xi = rng.random_range(-1.0..=1.0);
        }
    }

    fn step<R: Rng + ?Sized>(&self, x: &[f64], u: &[f64], _rng: &mut R, x_next: &mut [f64]) -> Step {
        let (p, v, f) = (x[0], x[1], u[0]);
        x_next[0] = p + DT * v;
        x_next[1] = v + DT * (f - STIFFNESS * p - FRICTION * v);
        let reward = -(p * p + VELOCITY_COST * v * v + FORCE_COST * f * f);
        let truncated = x_next.iter().any(|xi| xi.abs() > BOX);
        Step { reward, terminated: false, truncated }
    }
}

// --- 2. Its exact twin, for checking -------------------------------------------------------

/// The same system as an [`Lqr`]: `x' = Ax + Bu`, reward `−(xᵀQx + uᵀRu)`, start
/// `x₀ ~ N(0, S0)` with `S0 = I/3`, the covariance of the uniform start (the oracle's `J`
/// depends on the start only through `E[x₀x₀ᵀ]`). It ignores the box, which a stabilizing
/// policy never reaches here.
pub fn point_mass_lqr() -> Result<Lqr, EnvError> {
    let a = Matrix::from_rows(&[vec![1.0, DT], vec![-DT * STIFFNESS, 1.0 - DT * FRICTION]])?;
    let b = Matrix::from_rows(&[vec![0.0], vec![DT]])?;
    let q = Matrix::from_diag(&[1.0, VELOCITY_COST]);
    let r = Matrix::from_diag(&[FORCE_COST]);
    let mut params = LqrParams::new(a, b, q, r, GAMMA);
    params.s0 = Some(Matrix::from_diag(&[1.0 / 3.0; 2]));
    Lqr::new(params)
}

// --- 3. Training ---------------------------------------------------------------------------

/// One row of the learning curve, recorded by the observer.
#[derive(Debug, Clone, Copy)]
pub struct Point {
    /// Environment steps so far.
    pub step: usize,
    /// Actor updates so far.
    pub update: usize,
    /// Relative gap `(J* − J(K, 0))/|J*|` of the current mean policy (exact).
    pub gap: f64,
    /// The exploration σ.
    pub sigma: f64,
    /// The critic's condition estimate at the update.
    pub condition: f64,
}

/// What [`train`] found.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// Why the run ended.
    pub reason: Termination,
    /// Environment steps taken.
    pub steps: usize,
    /// Actor updates made.
    pub updates: usize,
    /// The learned gain `K` (`u = Kx`).
    pub k: Vec<f64>,
    /// The final exploration σ.
    pub sigma: f64,
    /// The optimal gain `K*` from the Riccati equation.
    pub k_star: Vec<f64>,
    /// `J(K, σ = 0)`, the exact return of the learned mean policy (`−∞` if it is unstable).
    pub j: f64,
    /// The optimal return `J*`.
    pub j_star: f64,
    /// `J(K = 0, σ = 0)`: where the run started.
    pub j_start: f64,
    /// The first step at which the mean policy was within 1% of `J*` (checked every update).
    pub first_within_1pct: Option<usize>,
    /// The learning curve, one point every [`Config::curve_every`] updates.
    pub curve: Vec<Point>,
}

impl Outcome {
    /// `(J* − J(K, 0))/|J*|`.
    pub fn gap(&self) -> f64 {
        (self.j_star - self.j) / self.j_star.abs()
    }
}

/// The exact `J(K, σ = 0)` of a policy's mean: `−∞` for a gain that does not stabilize.
fn mean_return(lqr: &Lqr, policy: &LinearGaussian) -> Result<f64, Box<dyn std::error::Error>> {
    let k = Matrix::from_row_major(1, 2, policy.gain().to_vec())?;
    Ok(lqr.expected_return(&k, &[0.0])?)
}

/// What to train with; [`Config::default`] is the guide's choice.
#[derive(Debug, Clone, Copy)]
pub struct Config {
    /// NAC's hyperparameters (step rule, critic, convergence test).
    pub params: NacParams,
    /// How θ holds the exploration σ.
    pub sigma_param: SigmaParam,
    /// The value basis' scale: the size of the states.
    pub basis_scale: f64,
    /// The RNG seed (stream 1).
    pub seed: u128,
    /// Environment steps.
    pub steps: usize,
    /// Record the learning curve every this many updates.
    pub curve_every: usize,
}

impl Default for Config {
    /// `NacParams::default()`, `SigmaParam::nc2008()`, basis scale 0.1, seed 1, 20 000 steps.
    fn default() -> Self {
        Self {
            params: NacParams::default(),
            sigma_param: SigmaParam::nc2008(),
            basis_scale: 0.1,
            seed: 1,
            steps: 20_000,
            curve_every: 10,
        }
    }
}

/// Trains NAC on [`PointMass`] from `K = 0`, σ = 1, and checks every update against the
/// exact oracle of [`point_mass_lqr`].
pub fn train(config: &Config) -> Result<Outcome, Box<dyn std::error::Error>> {
    let env = PointMass;
    // the policy u ~ N(Kx, σ²) from K = 0, σ = 1; with nc2008(), σ = 0.1 + 1/(1 + e^η)
    let policy = LinearGaussian::new(2, 1, &[0.0, 0.0], &[1.0], config.sigma_param)?;
    // the critic's value basis: the monomials of x/scale of degree 2, and a constant
    let basis = QuadraticBasis::new(2, config.basis_scale)?;
    let mut nac = Nac::new(config.params, &env, policy, basis)?;

    let lqr = point_mass_lqr()?;
    let optimum = lqr.optimal()?;
    let j_start = mean_return(&lqr, nac.policy())?;
    let mut curve = Vec::new();
    let mut first_within_1pct = None;
    let summary = Executor::new(Budget::steps(config.steps))
        .observe_every(1, |nac: &Nac<LinearGaussian, QuadraticBasis>, u: &NacUpdate| {
            let Ok(j) = mean_return(&lqr, nac.policy()) else { return false };
            let gap = (optimum.j - j) / optimum.j.abs();
            if gap <= 0.01 && first_within_1pct.is_none() {
                first_within_1pct = Some(u.step);
            }
            if u.update.is_multiple_of(config.curve_every) {
                let sigma = nac.policy().sigma(0);
                curve.push(Point {
                    step: u.step,
                    update: u.update,
                    gap,
                    sigma,
                    condition: u.critic_condition,
                });
            }
            true // keep going
        })
        .run(&mut nac, &env, &mut Pcg64::new(config.seed, 1));

    let policy = nac.policy();
    Ok(Outcome {
        reason: summary.reason,
        steps: summary.steps,
        updates: summary.updates,
        k: policy.gain().to_vec(),
        sigma: policy.sigma(0),
        k_star: optimum.k.as_slice().to_vec(),
        j: mean_return(&lqr, policy)?,
        j_star: optimum.j,
        j_start,
        first_within_1pct,
        curve,
    })
}

fn report(name: &str, o: &Outcome) {
    let first = o.first_within_1pct.map_or("never".to_string(), |s| format!("after {s} steps"));
    println!("{name}: {} after {} steps, {} updates", o.reason.name(), o.steps, o.updates);
    println!("  K = [{:+.6}, {:+.6}], σ = {:.3e}; J(K, 0) = {:.6}", o.k[0], o.k[1], o.sigma, o.j);
    println!("  gap (J* − J)/|J*| = {:.1e}; first within 1% of J*: {first}", o.gap());
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // the defaults: KL-bounded step (ε = 0.01 nats per update), recursive LSTD-Q critic
    let o = train(&Config::default())?;
    println!(
        "K* = [{:+.6}, {:+.6}], J* = {:.6}, J(0, 0) = {:.6}",
        o.k_star[0], o.k_star[1], o.j_star, o.j_start
    );
    println!("{:>7} {:>7} {:>10} {:>9} {:>9}", "step", "update", "gap", "σ", "cond");
    for p in &o.curve {
        println!("{:>7} {:>7} {:>10.1e} {:>9.3e} {:>9.1e}", p.step, p.update, p.gap, p.sigma, p.condition);
    }
    report("NacParams::default()", &o);

    // the paper's fixed step θ ← θ + αw: α is the system's own and has to be tuned
    report("NacParams::fixed(1.0)", &train(&Config { params: NacParams::fixed(1.0), ..Config::default() })?);
    // too large an α: the run ends normally, and only the oracle shows that the gain is unstable
    report(
        "NacParams::fixed(30.0)",
        &train(&Config { params: NacParams::fixed(30.0), ..Config::default() })?,
    );
    // σ without a floor: the KL-bounded step shrinks it by a constant ratio per update
    report("SigmaParam::Log", &train(&Config { sigma_param: SigmaParam::Log, ..Config::default() })?);
    Ok(())
}
