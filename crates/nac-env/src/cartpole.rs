//! The cart-pole of Peters, Vijayakumar & Schaal (2003) / NC-2008, Fig. 2.
//!
//! **Not** Gymnasium's discrete-action `CartPole-v1`: these are continuous-action balancing
//! tasks with a quadratic cost, 60 Hz, with the **cart acceleration** as the input.
//!
//! - [`CartPoleLinear`] ("Peters 2003 linear cart-pole, 60 Hz, cart-acceleration input"):
//!   an [`Lqr`] with `A = I + τ[[0,1,0,0],[0,0,0,0],[0,0,0,1],[0,0,ν,0]]`,
//!   `b = τ[0, 1, 0, ν/g]ᵀ`, `τ = 1/60 s`, `ν = 13.2 s⁻²`, `g = 9.81 m/s²`; state
//!   `[x, ẋ, θ, θ̇]`. Its oracle is the LQR oracle ([`CartPoleLinear::lqr`]).
//! - [`CartPoleNonlinear`]: the forward-Euler model `θ̈ = ν sin θ + (ν/g) u cos θ`, `ẍ = u`,
//!   whose Jacobian at the upright rest state is exactly the linear model.
//!
//! Both: reward `−(xᵀQx + Ru²)`, `Q = diag(1.25, 1, 12, 0.25)`, `R = 0.01`, `γ = 0.99`,
//! start `N(0, 0.1² I)`, no transition noise unless asked for. The time step is `τ = 1/60 s`
//! by default; `with_dt(dt)` chooses another one in `[MIN_DT, MAX_DT]` (the Euler matrices
//! follow `dt`; cost and `γ` stay per step). Leaving the admissible region
//! `|θ| ≤ π/6`, `|x| ≤ 1.5 m` reports `truncated = true` (never `terminated`): the objective is
//! the infinite-horizon return, the caller resets by drawing from the start distribution and
//! learners bootstrap from the real next state.

use crate::environment::{Environment, Step};
use crate::error::EnvError;
use crate::lqr::{Lqr, LqrParams};
use nac_linalg::Matrix;
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

/// Default time step `τ = 1/60 s` (60 Hz).
pub const TAU: f64 = 1.0 / 60.0;
/// Largest time step [`CartPoleLinear::with_dt`] and [`CartPoleNonlinear::with_dt`] accept,
/// `0.1 s` (10 Hz).
///
/// Forward Euler is a discretization of the continuous model only while the step is well
/// below the pole's time constant `1/√ν ≈ 0.275 s`. At `dt = 0.1`, `dt·√ν ≈ 0.36`: the
/// one-step growth of the unstable mode is `1 + dt√ν = 1.36` against the exact `e^{dt√ν} ≈
/// 1.44`, already a 5% error per step. Larger steps give a different system, not a coarser
/// simulation of this one, so they are refused.
pub const MAX_DT: f64 = 0.1;
/// Smallest time step accepted, `1e-6 s` (1 MHz). A floor that keeps the step meaningful:
/// for `dt` near `1e-16` the Euler update `x + dt·ẋ` rounds to `x` in `f64`, and `γ = 0.99` per
/// step would make the horizon (`100` steps) a fraction of a microsecond; `1e-6` leaves ten
/// orders of magnitude of margin and is far below any step a controller runs at.
pub const MIN_DT: f64 = 1e-6;
/// `ν = 13.2 s⁻²`, the pole's `g/l`-like constant of the model.
pub const NU: f64 = 13.2;
/// Gravity `g = 9.81 m/s²` (enters the input gain `ν/g`).
pub const GRAVITY: f64 = 9.81;
/// Discount `γ = 0.99` (inferred: it reproduces NC-2008's published gains).
pub const GAMMA: f64 = 0.99;
/// Diagonal of the state cost `Q`.
pub const Q_DIAG: [f64; 4] = [1.25, 1.0, 12.0, 0.25];
/// The action cost `R`.
pub const R_COST: f64 = 0.01;
/// Standard deviation of each start-state component (`x₀ ~ N(0, 0.1² I)`, PyBrain's choice).
pub const START_SD: f64 = 0.1;
/// Admissible pole angle `|θ| ≤ π/6`.
pub const THETA_LIMIT: f64 = std::f64::consts::FRAC_PI_6;
/// Admissible cart position `|x| ≤ 1.5 m`.
pub const X_LIMIT: f64 = 1.5;

/// `true` while `|θ| ≤ π/6` and `|x| ≤ 1.5` (state `[x, ẋ, θ, θ̇]`); `false` when either
/// coordinate is NaN.
///
/// # Panics
///
/// When `state.len() != 4` (a cart-pole state has four coordinates).
#[inline]
pub fn is_admissible(state: &[f64]) -> bool {
    assert!(
        state.len() == 4,
        "cartpole::is_admissible: a cart-pole state [x, x_dot, theta, theta_dot] has 4 coordinates, got {}",
        state.len()
    );
    state[0].abs() <= X_LIMIT && state[2].abs() <= THETA_LIMIT
}

fn check_noise_sd(sd: f64) -> Result<(), EnvError> {
    if !sd.is_finite() {
        return Err(EnvError::NonFinite { what: "noise_sd" });
    }
    if sd < 0.0 {
        return Err(EnvError::InvalidParameter {
            name: "noise_sd",
            reason: format!("must be >= 0, got {sd:?}"),
        });
    }
    Ok(())
}

fn check_dt(dt: f64) -> Result<(), EnvError> {
    if !dt.is_finite() {
        return Err(EnvError::NonFinite { what: "dt" });
    }
    if !(MIN_DT..=MAX_DT).contains(&dt) {
        return Err(EnvError::InvalidParameter {
            name: "dt",
            reason: format!("time step must be in [{MIN_DT}, {MAX_DT}] s, got {dt:?}"),
        });
    }
    Ok(())
}

/// The Peters 2003 linear cart-pole, 60 Hz, cart-acceleration input (Fig. 2 of the paper,
/// model as in `reproduction-spec.md`).
///
/// An [`Lqr`] plus the admissible region: stepping is the LQR's step with
/// `truncated = true` when the next state leaves `|θ| ≤ π/6`, `|x| ≤ 1.5`. Its exact oracle is
/// [`Lqr::evaluate`] on [`lqr`](Self::lqr) (which knows nothing of the region: the oracle's `J`
/// is the return of the untruncated linear system).
///
/// ```
/// use nac_env::CartPoleLinear;
/// let cp = CartPoleLinear::peters2003();
/// let opt = cp.lqr().optimal().unwrap();
/// assert!((opt.k.get(0, 2) + 82.1).abs() < 0.8); // NC-2008: K ≈ [5.71, 11.3, −82.1, −21.6]
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct CartPoleLinear {
    lqr: Lqr,
    noise_sd: f64,
    dt: f64,
}

impl CartPoleLinear {
    /// The model of the spec: 60 Hz (`τ = 1/60 s`), noise-free, `S0 = 0.01 I`, `γ = 0.99`.
    pub fn peters2003() -> Self {
        Self::build(TAU, 0.0).expect("the Peters 2003 constants are valid")
    }

    fn build(dt: f64, noise_sd: f64) -> Result<Self, EnvError> {
        check_dt(dt)?;
        check_noise_sd(noise_sd)?;
        let mut a = Matrix::identity(4);
        a[(0, 1)] = dt;
        a[(2, 3)] = dt;
        a[(3, 2)] = dt * NU;
        let b = Matrix::from_row_major(4, 1, vec![0.0, dt, 0.0, dt * NU / GRAVITY])?;
        let mut p = LqrParams::new(a, b, Matrix::from_diag(&Q_DIAG), Matrix::from_diag(&[R_COST]), GAMMA);
        p.s0 = Some(Matrix::identity(4).scaled(START_SD * START_SD));
        if noise_sd > 0.0 {
            p.w = Some(Matrix::identity(4).scaled(noise_sd * noise_sd));
        }
        Ok(Self { lqr: Lqr::new(p)?, noise_sd, dt })
    }

    /// The same model with i.i.d. transition noise of standard deviation `sd` on every state
    /// component (`W = sd² I`; PyBrain uses `0.001`), keeping the time step. Errors: `sd`
    /// negative or non-finite.
    pub fn with_noise_sd(self, sd: f64) -> Result<Self, EnvError> {
        Self::build(self.dt, sd)
    }

    /// The same model Euler-discretized with time step `dt` seconds instead of `1/60`
    /// (`A = I + dt·A_c`, `b = dt·b_c`), keeping the noise setting. The cost, `γ = 0.99`, the
    /// start distribution and the noise are per step and unchanged, so a different `dt` also
    /// changes the horizon in seconds (`1/(1 − γ)` steps) and the optimal gains.
    ///
    /// Errors: `NonFinite { what: "dt" }` for NaN or ±inf, `InvalidParameter { name: "dt" }`
    /// outside [`MIN_DT`]`..=`[`MAX_DT`] (so zero and negative steps are refused).
    pub fn with_dt(self, dt: f64) -> Result<Self, EnvError> {
        Self::build(dt, self.noise_sd)
    }

    /// The transition-noise standard deviation (0 by default).
    pub fn noise_sd(&self) -> f64 {
        self.noise_sd
    }

    /// The time step in seconds ([`TAU`] `= 1/60` by default).
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// The underlying LQR, whose oracle ([`Lqr::evaluate`], [`Lqr::optimal`]) is this
    /// model's.
    pub fn lqr(&self) -> &Lqr {
        &self.lqr
    }
}

impl Environment for CartPoleLinear {
    fn state_dim(&self) -> usize {
        4
    }

    fn action_dim(&self) -> usize {
        1
    }

    fn discount(&self) -> f64 {
        GAMMA
    }

    /// `x₀ ~ N(0, 0.1² I)`.
    fn reset<R: Rng + ?Sized>(&self, rng: &mut R, x: &mut [f64]) {
        self.lqr.reset(rng, x);
    }

    /// The LQR step; `truncated` when `x_next` leaves the admissible region.
    fn step<R: Rng + ?Sized>(&self, x: &[f64], u: &[f64], rng: &mut R, x_next: &mut [f64]) -> Step {
        let mut st = self.lqr.step(x, u, rng, x_next);
        st.truncated = !is_admissible(x_next);
        st
    }

    /// The linear model's (the admissible region does not change it: a gain that is
    /// unstable here is unstable even when every episode is truncated before it diverges).
    fn gain_radius(&self, gain: &[f64]) -> Option<f64> {
        self.lqr.gain_radius(gain)
    }

    /// The start distribution's, `0.1`.
    fn state_scale(&self) -> Option<f64> {
        self.lqr.state_scale()
    }
}

/// A nonlinear cart-pole for the paper's "extension to nonlinear systems": forward Euler, at
/// 60 Hz by default, of `ẍ = u`, `θ̈ = ν sin θ + (ν/g) u cos θ` (cart acceleration `u` as
/// input):
///
/// `x' = x + τẋ`, `ẋ' = ẋ + τu`, `θ' = θ + τθ̇`, `θ̇' = θ̇ + τ(ν sin θ + (ν/g) u cos θ)`.
///
/// `τ` is [`TAU`] `= 1/60 s` unless chosen with [`with_dt`](Self::with_dt). Its Jacobian at
/// the upright rest state (`x = 0`, `u = 0`) is exactly the `A`, `b` of the [`CartPoleLinear`]
/// model with the same `τ` ([`linearization`](Self::linearization)). Cost, discount, start
/// distribution, optional noise and the admissible region (leaving it is a truncation) are
/// those of [`CartPoleLinear`]. There is no exact oracle.
///
/// ```
/// use nac_env::CartPoleNonlinear;
/// let cp = CartPoleNonlinear::peters2003().with_dt(0.01).unwrap(); // 100 Hz
/// assert_eq!(cp.dt(), 0.01);
/// assert_eq!(cp.linearization().lqr().a().get(0, 1), 0.01);
/// assert!(CartPoleNonlinear::peters2003().with_dt(0.0).is_err());
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct CartPoleNonlinear {
    linear: CartPoleLinear,
}

impl CartPoleNonlinear {
    /// The nonlinear counterpart of [`CartPoleLinear::peters2003`] (60 Hz, noise-free).
    pub fn peters2003() -> Self {
        Self { linear: CartPoleLinear::peters2003() }
    }

    /// With i.i.d. transition noise of standard deviation `sd` added to every component after
    /// the Euler step, keeping the time step. Errors: `sd` negative or non-finite.
    pub fn with_noise_sd(self, sd: f64) -> Result<Self, EnvError> {
        Ok(Self { linear: self.linear.with_noise_sd(sd)? })
    }

    /// The same dynamics Euler-stepped with `dt` seconds instead of `1/60`, keeping the noise
    /// setting; cost and `γ` stay per step (see [`CartPoleLinear::with_dt`]). Errors:
    /// `NonFinite { what: "dt" }` for NaN or ±inf, `InvalidParameter { name: "dt" }` outside
    /// [`MIN_DT`]`..=`[`MAX_DT`].
    pub fn with_dt(self, dt: f64) -> Result<Self, EnvError> {
        Ok(Self { linear: self.linear.with_dt(dt)? })
    }

    /// The transition-noise standard deviation (0 by default).
    pub fn noise_sd(&self) -> f64 {
        self.linear.noise_sd()
    }

    /// The time step in seconds ([`TAU`] `= 1/60` by default).
    pub fn dt(&self) -> f64 {
        self.linear.dt
    }

    /// The linearization at the upright rest state (the same time step and noise setting).
    pub fn linearization(&self) -> &CartPoleLinear {
        &self.linear
    }
}

impl Environment for CartPoleNonlinear {
    fn state_dim(&self) -> usize {
        4
    }

    fn action_dim(&self) -> usize {
        1
    }

    fn discount(&self) -> f64 {
        GAMMA
    }

    /// `x₀ ~ N(0, 0.1² I)`.
    fn reset<R: Rng + ?Sized>(&self, rng: &mut R, x: &mut [f64]) {
        self.linear.reset(rng, x);
    }

    /// The start distribution's, `0.1` (no exact oracle, so no
    /// [`gain_radius`](Environment::gain_radius)).
    fn state_scale(&self) -> Option<f64> {
        self.linear.state_scale()
    }

    /// The Euler step (plus noise if configured); `truncated` when `x_next` leaves the
    /// admissible region.
    fn step<R: Rng + ?Sized>(&self, x: &[f64], u: &[f64], rng: &mut R, x_next: &mut [f64]) -> Step {
        debug_assert!(x.len() == 4 && u.len() == 1 && x_next.len() == 4);
        let (pos, vel, th, om, a) = (x[0], x[1], x[2], x[3], u[0]);
        let dt = self.linear.dt;
        x_next[0] = pos + dt * vel;
        x_next[1] = vel + dt * a;
        x_next[2] = th + dt * om;
        x_next[3] = om + dt * (NU * th.sin() + NU / GRAVITY * a * th.cos());
        let sd = self.linear.noise_sd;
        if sd > 0.0 {
            for xi in x_next.iter_mut() {
                let z: f64 = StandardNormal.sample(rng);
                *xi += sd * z;
            }
        }
        Step { reward: self.linear.lqr.reward(x, u), terminated: false, truncated: !is_admissible(x_next) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::RngExt;
    use rand_pcg::Pcg64;

    #[test]
    fn optimum_matches_nc2008_gains_and_return() {
        let cp = CartPoleLinear::peters2003();
        let opt = cp.lqr().optimal().unwrap();
        let published = [5.71, 11.3, -82.1, -21.6];
        for (i, &p) in published.iter().enumerate() {
            let k = opt.k.get(0, i);
            assert!((k - p).abs() <= 0.01 * p.abs(), "K*[{i}] = {k} vs {p}");
        }
        assert!((opt.j + 10.2564).abs() < 1e-3, "J* = {}", opt.j);
        let noisy = CartPoleLinear::peters2003().with_noise_sd(0.001).unwrap();
        let jn = noisy.lqr().optimal().unwrap().j;
        assert!((jn + 10.3579).abs() < 1e-3, "noisy J* = {jn}");
        // at K* with σ = 0.1, J is about 0.13% worse (spec)
        let j01 = cp.lqr().expected_return(&opt.k, &[0.1]).unwrap();
        assert!((j01 / opt.j - 1.0 - 0.0013).abs() < 3e-4, "J(K*, 0.1)/J* = {}", j01 / opt.j);
    }

    #[test]
    fn noise_option_is_validated() {
        assert!(CartPoleLinear::peters2003().with_noise_sd(-1.0).is_err());
        assert!(CartPoleLinear::peters2003().with_noise_sd(f64::NAN).is_err());
        let cp = CartPoleLinear::peters2003().with_noise_sd(0.001).unwrap();
        assert!((cp.lqr().w().get(2, 2) - 1e-6).abs() < 1e-18);
        assert_eq!(CartPoleLinear::peters2003().lqr().w().max_abs(), 0.0);
    }

    #[test]
    fn leaving_the_region_is_a_truncation() {
        let mut rng = Pcg64::new(1, 1);
        let lin = CartPoleLinear::peters2003();
        let non = CartPoleNonlinear::peters2003();
        let mut xn = [0.0; 4];
        fn check<E: Environment>(env: &E, rng: &mut Pcg64, xn: &mut [f64]) {
            let st = env.step(&[0.0, 0.0, 0.5, 3.0], &[0.0], rng, xn);
            assert!(st.truncated && !st.terminated);
            let st = env.step(&[1.49, 3.0, 0.0, 0.0], &[0.0], rng, xn);
            assert!(st.truncated && !st.terminated);
            let st = env.step(&[0.1, 0.0, 0.1, 0.0], &[0.0], rng, xn);
            assert!(!st.truncated && !st.terminated);
        }
        check(&lin, &mut rng, &mut xn);
        check(&non, &mut rng, &mut xn);
        let mut x = [0.0; 4];
        lin.reset(&mut rng, &mut x);
        assert!(x.iter().all(|v| v.abs() < 1.0));
        non.reset(&mut rng, &mut x);
        assert_eq!((non.state_dim(), non.action_dim(), non.discount()), (4, 1, 0.99));
        // same cost as the linear model
        let s1 = lin.step(&[0.1, 0.2, 0.05, -0.1], &[0.3], &mut rng, &mut xn);
        let s2 = non.step(&[0.1, 0.2, 0.05, -0.1], &[0.3], &mut rng, &mut xn);
        assert_eq!(s1.reward, s2.reward);
        let expected = -(1.25 * 0.01 + 0.04 + 12.0 * 0.0025 + 0.25 * 0.01 + 0.01 * 0.09);
        assert!((s1.reward - expected).abs() < 1e-15);
    }

    /// The Euler-discretized linear model at time step `dt`, written out independently of
    /// `CartPoleLinear::build`: `[A | b] = [I + dt·A_c | dt·b_c]`, `A_c = [[0,1,0,0],
    /// [0,0,0,0],[0,0,0,1],[0,0,ν,0]]`, `b_c = [0, 1, 0, ν/g]ᵀ`.
    fn euler_linear_model(dt: f64) -> [[f64; 5]; 4] {
        [
            [1.0, dt, 0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.0, dt],
            [0.0, 0.0, 1.0, dt, 0.0],
            [0.0, 0.0, dt * NU, 1.0, dt * NU / GRAVITY],
        ]
    }

    /// Central differences of the nonlinear step at the upright rest state, checked against
    /// the linearization's `A`, `b` and against [`euler_linear_model`]. With `h = 1e-6` the
    /// truncation error is `O(h²)` times third derivatives of order `dt·ν` (≤ 1e-12) and the
    /// rounding error is about `ε·|x'|/h ≈ 1e-10`, so `1e-9` is a safe bound.
    fn check_jacobian_at_upright(non: &CartPoleNonlinear) {
        let lqr = non.linearization().lqr();
        let reference = euler_linear_model(non.dt());
        let mut rng = Pcg64::new(2, 2);
        let h = 1e-6;
        let (mut xp, mut xm) = ([0.0; 4], [0.0; 4]);
        for j in 0..5 {
            let (mut zp, mut zm) = ([0.0; 5], [0.0; 5]);
            zp[j] = h;
            zm[j] = -h;
            non.step(&zp[..4], &zp[4..], &mut rng, &mut xp);
            non.step(&zm[..4], &zm[4..], &mut rng, &mut xm);
            for i in 0..4 {
                let fd = (xp[i] - xm[i]) / (2.0 * h);
                let exact = if j < 4 { lqr.a().get(i, j) } else { lqr.b().get(i, 0) };
                assert!((fd - exact).abs() < 1e-9, "dt {}: d x'[{i}] / d z[{j}]: {fd} vs {exact}", non.dt());
                assert!(
                    (exact - reference[i][j]).abs() <= 1e-15,
                    "dt {}: linearization [{i}][{j}] = {exact} vs Euler {}",
                    non.dt(),
                    reference[i][j]
                );
            }
        }
    }

    #[test]
    fn nonlinear_jacobian_at_upright_is_the_linear_model() {
        check_jacobian_at_upright(&CartPoleNonlinear::peters2003());
    }

    #[test]
    fn jacobian_matches_the_euler_linear_model_at_other_time_steps() {
        for dt in [1.0 / 120.0, 0.01, 0.05, MAX_DT] {
            let non = CartPoleNonlinear::peters2003().with_dt(dt).unwrap();
            assert_eq!(non.dt(), dt);
            assert_eq!(non.linearization().dt(), dt);
            check_jacobian_at_upright(&non);
        }
        // the linear model at another step still has its optimum (controllable, stabilizable)
        let lin = CartPoleLinear::peters2003().with_dt(0.01).unwrap();
        let opt = lin.lqr().optimal().unwrap();
        assert!(opt.scaled_radius < 1.0 && opt.j.is_finite());
    }

    #[test]
    fn default_time_step_is_60_hz_bit_for_bit() {
        let non = CartPoleNonlinear::peters2003();
        assert_eq!(non.dt(), TAU);
        assert_eq!(TAU, 1.0 / 60.0);
        assert_eq!(non, CartPoleNonlinear::peters2003().with_dt(1.0 / 60.0).unwrap());
        assert_eq!(CartPoleLinear::peters2003(), CartPoleLinear::peters2003().with_dt(TAU).unwrap());
        // the step is the original expression with the constant τ, bit for bit
        let mut rng = Pcg64::new(7, 3);
        let mut xn = [0.0; 4];
        for _ in 0..1000 {
            let x: [f64; 4] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
            let u = [rng.random_range(-5.0..5.0)];
            non.step(&x, &u, &mut rng, &mut xn);
            let expected = [
                x[0] + TAU * x[1],
                x[1] + TAU * u[0],
                x[2] + TAU * x[3],
                x[3] + TAU * (NU * x[2].sin() + NU / GRAVITY * u[0] * x[2].cos()),
            ];
            assert_eq!(xn, expected);
        }
        // and so is the linear model
        let lqr = CartPoleLinear::peters2003().lqr().clone();
        assert_eq!((lqr.a().get(0, 1), lqr.a().get(3, 2)), (TAU, TAU * NU));
        assert_eq!(lqr.b().get(3, 0), TAU * NU / GRAVITY);
    }

    #[test]
    fn time_step_is_validated_and_composes_with_noise() {
        for dt in [0.0, -0.01, MIN_DT / 2.0, MAX_DT * 1.01, 1.0] {
            let err = CartPoleNonlinear::peters2003().with_dt(dt).unwrap_err();
            assert!(matches!(err, EnvError::InvalidParameter { name: "dt", .. }), "dt {dt}: {err:?}");
            assert!(CartPoleLinear::peters2003().with_dt(dt).is_err());
        }
        for dt in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let err = CartPoleNonlinear::peters2003().with_dt(dt).unwrap_err();
            assert!(matches!(err, EnvError::NonFinite { what: "dt" }), "dt {dt}: {err:?}");
        }
        assert!(CartPoleNonlinear::peters2003().with_dt(MIN_DT).is_ok());
        // each option keeps the other
        let a = CartPoleNonlinear::peters2003().with_dt(0.02).unwrap().with_noise_sd(0.001).unwrap();
        let b = CartPoleNonlinear::peters2003().with_noise_sd(0.001).unwrap().with_dt(0.02).unwrap();
        assert_eq!(a, b);
        assert_eq!((a.dt(), a.noise_sd()), (0.02, 0.001));
        assert!((a.linearization().lqr().w().get(1, 1) - 1e-6).abs() < 1e-18);
    }

    #[test]
    fn admissible_region() {
        assert!(is_admissible(&[1.5, 100.0, -THETA_LIMIT, 100.0]));
        assert!(!is_admissible(&[1.6, 0.0, 0.0, 0.0]));
        assert!(!is_admissible(&[0.0, 0.0, 0.6, 0.0]));
        assert!(!is_admissible(&[f64::NAN, 0.0, 0.0, 0.0]));
    }

    #[test]
    #[should_panic(
        expected = "cartpole::is_admissible: a cart-pole state [x, x_dot, theta, theta_dot] has 4 coordinates, got 2"
    )]
    fn is_admissible_refuses_a_short_state() {
        is_admissible(&[0.0, 0.0]);
    }
}
