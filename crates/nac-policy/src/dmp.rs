//! Dynamic movement primitives (DMPs), their PD tracking, and the action-space exploring
//! [`PrimitivePolicy`].
//!
//! # The DMP
//!
//! One primitive per joint, all sharing the canonical phase `x` (Ijspeert, Nakanishi & Schaal;
//! the form Peters & Schaal 2008 learn with episodic NAC):
//!
//! ```text
//! τ ż = αz (βz (g − y) − z) + f(x),     τ ẏ = z,     τ ẋ = −αx x,   x(0) = 1
//! f(x) = αz βz · Σ_k ψ_k(x) w_k x / Σ_k ψ_k(x),   ψ_k(x) = exp(−h_k (x − c_k)²)
//! ```
//!
//! started at rest, `y(0) = y0`, `z(0) = 0`. We use **no** `(g − y0)` factor in `f`, so the
//! desired trajectory is affine in the weights *and* the goal jointly (the goal offsets are
//! learned next to the weights); the factor `αz βz` (the transformation system's stiffness)
//! makes a weight a displacement in the units of `y` (rad), on the scale of the goal offsets.
//! Constants ([`DmpParams::default`]): `αz = 25`, `βz = αz/4` (critically damped:
//! `y(t) = g + (y0 − g)(1 + ωt)e^{−ωt}`, `ω = αz/(2τ)`, without forcing), `τ` = the
//! movement's `duration`, `αx = ln 100` so that the phase is `x(τ) = 0.01` at the end of the
//! movement; `K` centres `c_k = x(t_k)` at the times `t_k = kτ/(K−1)` spaced evenly over the
//! movement, widths `h_k = 1/(c_{k+1} − c_k)²` (neighbouring basis functions cross at
//! `e^{−1/4}`; the last width repeats the one before).
//!
//! # Integration and the precomputed response
//!
//! The DMP is integrated with classical RK4 at [`DMP_SUBSTEPS`] steps per control period `dt`
//! and sampled at the control rate, `k = 0, …, H` (`t = k·dt`). The `(z, y)` system is
//! linear with inputs `g` and `f`, and RK4 of a linear system is linear in its inputs, so
//! the sampled trajectory is exactly (to rounding) the superposition
//!
//! ```text
//! y_d(k) = y0 + (g − y0) b(k) + Σ_k w_k c_k(k),   ẏ_d(k) = (g − y0) ḃ(k) + Σ_k w_k ċ_k(k)
//! ```
//!
//! of the responses to a unit goal (`b`) and to each unit weight (`c_k`), computed once by
//! [`Dmp::new`]. A desired state then costs `O(K)` per joint instead of an integration, and
//! [`PrimitivePolicy::set_params`] tabulates the whole trajectory once per parameter vector,
//! so a rollout's per-step mean costs `O(N)`.
//!
//! # Tracking and exploration
//!
//! [`PrimitiveController`] maps the parameters `θ = [w (N×K, joint-major); goal offsets (N)]`
//! (goal `g = q0 + offset`; or weights only, with a fixed goal) to the desired trajectory and
//! to the PD torque `τ = Kp (y_d − q) + Kd (ẏ_d − q̇)` (diagonal gains) on the state
//! `[q (N), q̇ (N), t]` of `nac_env::ReachingTask`. [`PrimitivePolicy`] adds Gaussian torque
//! noise per joint and step, `u ~ N(μ(x; θ), diag σ²)` with σ fixed (not in θ).

use crate::error::{check_finite, check_len, check_vec, invalid};
use crate::{Policy, PolicyError};
use rand_distr::{Distribution, StandardNormal};

/// RK4 steps of the DMP per control period.
pub const DMP_SUBSTEPS: usize = 10;

/// Constants of a [`Dmp`] (module docs).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DmpParams {
    /// Number of Gaussian basis functions `K ≥ 1`.
    pub n_basis: usize,
    /// `αz > 0`.
    pub alpha_z: f64,
    /// `βz > 0` (`αz/4`: critically damped).
    pub beta_z: f64,
    /// `αx > 0` of the canonical system.
    pub alpha_x: f64,
    /// The movement's duration `τ > 0`, s (also the DMP's time constant).
    pub duration: f64,
}

impl Default for DmpParams {
    /// `K = 10`, `αz = 25`, `βz = 6.25`, `αx = ln 100`, `τ = 1 s`.
    fn default() -> Self {
        Self { n_basis: 10, alpha_z: 25.0, beta_z: 6.25, alpha_x: 100f64.ln(), duration: 1.0 }
    }
}

impl DmpParams {
    /// The defaults with `K` basis functions.
    pub fn with_basis(n_basis: usize) -> Self {
        Self { n_basis, ..Self::default() }
    }

    /// Checks every constant.
    pub fn validate(&self) -> Result<(), PolicyError> {
        if self.n_basis == 0 {
            return Err(invalid("n_basis", "a DMP needs at least one basis function"));
        }
        for (name, v) in [
            ("alpha_z", self.alpha_z),
            ("beta_z", self.beta_z),
            ("alpha_x", self.alpha_x),
            ("duration", self.duration),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(invalid(name, format!("must be finite and > 0, got {v:?}")));
            }
        }
        Ok(())
    }
}

/// A DMP sampled at the control rate, with its precomputed responses (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct Dmp {
    params: DmpParams,
    dt: f64,
    horizon: usize,
    centres: Vec<f64>,
    widths: Vec<f64>,
    /// `[b(k), ḃ(k)]` for `k = 0..=H`.
    goal: Vec<[f64; 2]>,
    /// `c_i(k)` at `k·K + i`.
    weight_y: Vec<f64>,
    /// `ċ_i(k)` at `k·K + i`.
    weight_yd: Vec<f64>,
}

impl Dmp {
    /// Integrates the responses for `horizon` control periods of `dt` seconds.
    ///
    /// Errors: invalid [`DmpParams`]; `dt` not finite and positive; `horizon = 0`.
    pub fn new(params: DmpParams, dt: f64, horizon: usize) -> Result<Self, PolicyError> {
        params.validate()?;
        if !(dt.is_finite() && dt > 0.0) {
            return Err(invalid("dt", format!("must be finite and > 0, got {dt:?}")));
        }
        if horizon == 0 {
            return Err(invalid("horizon", "must be at least 1 step"));
        }
        let kb = params.n_basis;
        let centres: Vec<f64> = (0..kb)
            .map(|k| {
                let frac = if kb == 1 { 0.5 } else { k as f64 / (kb - 1) as f64 };
                (-params.alpha_x * frac).exp()
            })
            .collect();
        let widths: Vec<f64> = (0..kb)
            .map(|k| match kb {
                1 => 1.0,
                _ => {
                    let j = k.min(kb - 2);
                    1.0 / (centres[j + 1] - centres[j]).powi(2)
                }
            })
            .collect();
        let mut dmp = Self {
            params,
            dt,
            horizon,
            centres,
            widths,
            goal: Vec::new(),
            weight_y: vec![0.0; (horizon + 1) * kb],
            weight_yd: vec![0.0; (horizon + 1) * kb],
        };
        let (mut y, mut yd) = (vec![0.0; horizon + 1], vec![0.0; horizon + 1]);
        let mut w = vec![0.0; kb];
        dmp.integrate(0.0, 1.0, &w, &mut y, &mut yd);
        dmp.goal = y.iter().zip(&yd).map(|(&a, &b)| [a, b]).collect();
        for i in 0..kb {
            w.fill(0.0);
            w[i] = 1.0;
            dmp.integrate(0.0, 0.0, &w, &mut y, &mut yd);
            for k in 0..=horizon {
                dmp.weight_y[k * kb + i] = y[k];
                dmp.weight_yd[k * kb + i] = yd[k];
            }
        }
        Ok(dmp)
    }

    /// The constants.
    pub fn params(&self) -> &DmpParams {
        &self.params
    }

    /// The control period `dt`.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// The number of control periods `H` (samples `k = 0..=H`).
    pub fn horizon(&self) -> usize {
        self.horizon
    }

    /// Number of basis functions `K`.
    pub fn n_basis(&self) -> usize {
        self.params.n_basis
    }

    /// The basis centres `c_k` (in the phase `x`).
    pub fn centres(&self) -> &[f64] {
        &self.centres
    }

    /// The basis widths `h_k`.
    pub fn widths(&self) -> &[f64] {
        &self.widths
    }

    /// The forcing term `f(x)` for the weights `w` (length `K`).
    pub fn forcing(&self, x: f64, w: &[f64]) -> f64 {
        let (mut num, mut den) = (0.0, 0.0);
        for k in 0..self.params.n_basis {
            let psi = (-self.widths[k] * (x - self.centres[k]).powi(2)).exp();
            num += psi * w[k];
            den += psi;
        }
        self.params.alpha_z * self.params.beta_z * num * x / den
    }

    /// The direct route: RK4-integrates `(x, z, y)` from `y0` with goal `g` and weights `w`,
    /// writing `y(k·dt)` and `ẏ(k·dt)` for `k = 0..=H` into `y` and `yd` (length `H + 1`).
    ///
    /// # Panics
    ///
    /// When `w.len() != K` or an output's length is not `H + 1`.
    pub fn integrate(&self, y0: f64, g: f64, w: &[f64], y: &mut [f64], yd: &mut [f64]) {
        assert!(w.len() == self.params.n_basis, "Dmp::integrate: w needs length K");
        assert!(
            y.len() == self.horizon + 1 && yd.len() == self.horizon + 1,
            "Dmp::integrate: outputs need H + 1"
        );
        let DmpParams { alpha_z, beta_z, alpha_x, duration: tau, .. } = self.params;
        let f = |s: [f64; 3]| -> [f64; 3] {
            let [x, z, yy] = s;
            [-alpha_x * x / tau, (alpha_z * (beta_z * (g - yy) - z) + self.forcing(x, w)) / tau, z / tau]
        };
        let h = self.dt / DMP_SUBSTEPS as f64;
        let mut s = [1.0, 0.0, y0];
        y[0] = y0;
        yd[0] = 0.0;
        for k in 1..=self.horizon {
            for _ in 0..DMP_SUBSTEPS {
                let k1 = f(s);
                let k2 = f(std::array::from_fn(|i| s[i] + 0.5 * h * k1[i]));
                let k3 = f(std::array::from_fn(|i| s[i] + 0.5 * h * k2[i]));
                let k4 = f(std::array::from_fn(|i| s[i] + h * k3[i]));
                for i in 0..3 {
                    s[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
                }
            }
            y[k] = s[2];
            yd[k] = s[1] / tau;
        }
    }

    /// The superposition route: `(y_d, ẏ_d)` at sample `k ≤ H` from the precomputed
    /// responses (`O(K)`).
    pub fn desired(&self, k: usize, y0: f64, g: f64, w: &[f64]) -> (f64, f64) {
        let kb = self.params.n_basis;
        let [b, bd] = self.goal[k];
        let (cy, cyd) = (&self.weight_y[k * kb..(k + 1) * kb], &self.weight_yd[k * kb..(k + 1) * kb]);
        let (mut y, mut yd) = (y0 + (g - y0) * b, (g - y0) * bd);
        for i in 0..kb {
            y += w[i] * cy[i];
            yd += w[i] * cyd[i];
        }
        (y, yd)
    }

    /// The unit-goal response `(b(k), ḃ(k))`.
    pub fn goal_response(&self, k: usize) -> (f64, f64) {
        (self.goal[k][0], self.goal[k][1])
    }

    /// The unit-weight responses `c_i(k)` and `ċ_i(k)`, `i = 0..K`.
    pub fn weight_response(&self, k: usize) -> (&[f64], &[f64]) {
        let kb = self.params.n_basis;
        (&self.weight_y[k * kb..(k + 1) * kb], &self.weight_yd[k * kb..(k + 1) * kb])
    }
}

/// Where a primitive's goal comes from.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum GoalParam {
    /// `g = q0 + offset`, the offsets the last `N` entries of θ (the default).
    Learned,
    /// `g = q0 + offsets` with these fixed offsets; θ holds the weights only.
    Fixed(Vec<f64>),
}

/// The largest number of joints a [`PrimitiveController`] takes (the stack buffers' size).
pub const MAX_JOINTS: usize = 16;

/// The deterministic map `θ → desired trajectory → PD torque` (module docs), shared by
/// [`PrimitivePolicy`] and `nac_motor::PrimitiveEpisode`.
///
/// The gains are `N × N` matrices (row-major), `τ = Kp (y_d − q) + Kd (ẏ_d − q̇)`: diagonal
/// matrices are joint-wise PD; `nac_motor`'s default scales both by the arm's mass matrix at
/// the start, which keeps the sampled loop stable on long chains whose distal links are
/// light (joint-wise gains are not, see `docs/environments-arm.md`).
#[derive(Debug, Clone, PartialEq)]
pub struct PrimitiveController {
    dmp: Dmp,
    n: usize,
    q0: Vec<f64>,
    kp: Vec<f64>,
    kd: Vec<f64>,
    goal: GoalParam,
}

impl PrimitiveController {
    /// `N = q0.len()` joints (`1 ≤ N ≤ MAX_JOINTS`) starting at `q0`, gain matrices `kp`,
    /// `kd` (row-major `N × N`, finite), one DMP per joint.
    ///
    /// Errors: `N` out of range, wrong lengths, non-finite entries, fixed goal offsets of the
    /// wrong length or non-finite.
    pub fn new(dmp: Dmp, q0: &[f64], kp: &[f64], kd: &[f64], goal: GoalParam) -> Result<Self, PolicyError> {
        let n = q0.len();
        if n == 0 || n > MAX_JOINTS {
            return Err(invalid(
                "q0",
                format!("the number of joints must be in 1..={MAX_JOINTS}, got {n:?}"),
            ));
        }
        check_finite("q0", q0)?;
        check_vec("kp", kp, n * n)?;
        check_vec("kd", kd, n * n)?;
        if let GoalParam::Fixed(off) = &goal {
            check_vec("goal offsets", off, n)?;
        }
        Ok(Self { dmp, n, q0: q0.to_vec(), kp: kp.to_vec(), kd: kd.to_vec(), goal })
    }

    /// Diagonal gain matrices from per-joint gains (joint-wise PD).
    pub fn diagonal(kp: &[f64], kd: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let n = kp.len();
        let (mut a, mut b) = (vec![0.0; n * n], vec![0.0; n * n]);
        for i in 0..n {
            a[i * n + i] = kp[i];
            b[i * n + i] = kd.get(i).copied().unwrap_or(f64::NAN);
        }
        (a, b)
    }

    /// The DMP.
    pub fn dmp(&self) -> &Dmp {
        &self.dmp
    }

    /// Number of joints `N`.
    pub fn n_joints(&self) -> usize {
        self.n
    }

    /// The start `q0`.
    pub fn q0(&self) -> &[f64] {
        &self.q0
    }

    /// The gain matrices `(Kp, Kd)`, row-major `N × N`.
    pub fn gains(&self) -> (&[f64], &[f64]) {
        (&self.kp, &self.kd)
    }

    /// The goal parameterization.
    pub fn goal_param(&self) -> &GoalParam {
        &self.goal
    }

    /// `dim θ = N·K` (+ `N` with learned goals).
    pub fn num_params(&self) -> usize {
        let w = self.n * self.dmp.n_basis();
        if matches!(self.goal, GoalParam::Learned) { w + self.n } else { w }
    }

    /// Checks θ's length and finiteness.
    pub fn check_params(&self, theta: &[f64]) -> Result<(), PolicyError> {
        check_len("theta", theta, self.num_params())?;
        check_finite("theta", theta)
    }

    /// The goal offset of joint `j` under θ.
    #[inline]
    fn offset(&self, theta: &[f64], j: usize) -> f64 {
        match &self.goal {
            GoalParam::Learned => theta[self.n * self.dmp.n_basis() + j],
            GoalParam::Fixed(off) => off[j],
        }
    }

    /// The desired `(y_d, ẏ_d)` of every joint at sample `k ≤ H` (clamped to `H`), `O(NK)`.
    pub fn desired(&self, theta: &[f64], k: usize, y: &mut [f64], yd: &mut [f64]) {
        let k = k.min(self.dmp.horizon());
        let kb = self.dmp.n_basis();
        for j in 0..self.n {
            let y0 = self.q0[j];
            let g = y0 + self.offset(theta, j);
            (y[j], yd[j]) = self.dmp.desired(k, y0, g, &theta[j * kb..(j + 1) * kb]);
        }
    }

    /// The whole desired trajectory, row-major `(H + 1) × N`, into `y` and `yd`.
    pub fn trajectory(&self, theta: &[f64], y: &mut [f64], yd: &mut [f64]) {
        let n = self.n;
        for k in 0..=self.dmp.horizon() {
            self.desired(theta, k, &mut y[k * n..(k + 1) * n], &mut yd[k * n..(k + 1) * n]);
        }
    }

    /// The PD torque `τ = Kp (y_d − q) + Kd (ẏ_d − q̇)` into `tau` (`O(N²)`).
    #[inline]
    pub fn torque(&self, y: &[f64], yd: &[f64], q: &[f64], qd: &[f64], tau: &mut [f64]) {
        let n = self.n;
        let (mut e, mut ed) = ([0.0; MAX_JOINTS], [0.0; MAX_JOINTS]);
        for j in 0..n {
            e[j] = y[j] - q[j];
            ed[j] = yd[j] - qd[j];
        }
        for i in 0..n {
            let (kp, kd) = (&self.kp[i * n..(i + 1) * n], &self.kd[i * n..(i + 1) * n]);
            let mut t = 0.0;
            for j in 0..n {
                t += kp[j] * e[j] + kd[j] * ed[j];
            }
            tau[i] = t;
        }
    }

    /// The control step index of the state `[q, q̇, t]`: `round(t/dt)` clamped to `0..=H`.
    #[inline]
    pub fn step_index(&self, x: &[f64]) -> usize {
        let t = x[2 * self.n];
        if t > 0.0 { ((t / self.dmp.dt()).round() as usize).min(self.dmp.horizon()) } else { 0 }
    }
}

/// Action-space exploration around a PD-tracked DMP: `u ~ N(μ(x; θ), diag σ²)`,
/// `μ = Kp (y_d(t; θ) − q) + Kd (ẏ_d(t; θ) − q̇)` on the state `[q (N), q̇ (N), t]`, σ fixed
/// per joint (not in θ; module docs for θ's layout).
///
/// With `ε = u − μ`, `a = Kpᵀ(ε/σ²)` and `b = Kdᵀ(ε/σ²)` (elementwise `ε_i/σ_i²`), the score
/// is `ψ_{w_jk} = a_j c_k(t) + b_j ċ_k(t)` and `ψ_{g_j} = a_j b(t) + b_j ḃ(t)` (the
/// responses of the module docs); the point Fisher is `F = Σ_i ∇_θμ_i ∇_θμ_iᵀ / σ_i²`, with
/// `∂μ_i/∂w_jk = Kp_ij c_k + Kd_ij ċ_k` and `∂μ_i/∂g_j = Kp_ij b + Kd_ij ḃ`.
///
/// [`set_params`](Policy::set_params) tabulates the desired trajectory (`O(H N K)`), so
/// [`sample`](Policy::sample) and [`log_prob`](Policy::log_prob) cost `O(N²)` (the gain
/// product); [`score`](Policy::score) writes `dim θ` entries.
#[derive(Debug, Clone, PartialEq)]
pub struct PrimitivePolicy {
    ctrl: PrimitiveController,
    theta: Vec<f64>,
    sigma: Vec<f64>,
    inv_var: Vec<f64>,
    log_norm: f64,
    /// `y_d`, row-major `(H + 1) × N`.
    y: Vec<f64>,
    /// `ẏ_d`, row-major `(H + 1) × N`.
    yd: Vec<f64>,
}

impl PrimitivePolicy {
    /// The policy at θ (length [`PrimitiveController::num_params`]) with exploration σ per
    /// joint (length `N`, finite, `> 0`).
    pub fn new(ctrl: PrimitiveController, theta: &[f64], sigma: &[f64]) -> Result<Self, PolicyError> {
        let n = ctrl.n_joints();
        check_vec("sigma", sigma, n)?;
        if let Some(index) = sigma.iter().position(|s| *s <= 0.0) {
            return Err(PolicyError::NonPositiveSigma { index, value: sigma[index] });
        }
        let rows = (ctrl.dmp().horizon() + 1) * n;
        let log_norm =
            sigma.iter().map(|s| s.ln()).sum::<f64>() + 0.5 * n as f64 * (2.0 * std::f64::consts::PI).ln();
        let mut pi = Self {
            theta: vec![0.0; ctrl.num_params()],
            inv_var: sigma.iter().map(|s| 1.0 / (s * s)).collect(),
            sigma: sigma.to_vec(),
            log_norm,
            y: vec![0.0; rows],
            yd: vec![0.0; rows],
            ctrl,
        };
        pi.set_params(theta)?;
        Ok(pi)
    }

    /// The controller.
    pub fn controller(&self) -> &PrimitiveController {
        &self.ctrl
    }

    /// The exploration σ per joint.
    pub fn sigmas(&self) -> &[f64] {
        &self.sigma
    }

    /// The mean torque `μ(x; θ)` into `out` (length `N`).
    #[inline]
    pub fn mean(&self, x: &[f64], out: &mut [f64]) {
        let n = self.ctrl.n;
        let k = self.ctrl.step_index(x);
        let (y, yd) = (&self.y[k * n..(k + 1) * n], &self.yd[k * n..(k + 1) * n]);
        self.ctrl.torque(y, yd, &x[..n], &x[n..2 * n], out);
    }

    /// `ε_i/σ_i²` of the action `u` at `x` into `out[..N]`.
    #[inline]
    fn scaled_noise(&self, x: &[f64], u: &[f64], out: &mut [f64; MAX_JOINTS]) {
        let n = self.ctrl.n;
        self.mean(x, &mut out[..n]);
        for i in 0..n {
            out[i] = (u[i] - out[i]) * self.inv_var[i];
        }
    }
}

impl Policy for PrimitivePolicy {
    fn state_dim(&self) -> usize {
        2 * self.ctrl.n + 1
    }

    fn action_dim(&self) -> usize {
        self.ctrl.n
    }

    fn num_params(&self) -> usize {
        self.theta.len()
    }

    fn params(&self) -> &[f64] {
        &self.theta
    }

    /// Errors: wrong length, non-finite entry. Unchanged on error.
    fn set_params(&mut self, theta: &[f64]) -> Result<(), PolicyError> {
        self.ctrl.check_params(theta)?;
        self.theta.copy_from_slice(theta);
        self.ctrl.trajectory(theta, &mut self.y, &mut self.yd);
        Ok(())
    }

    fn sample<R: rand::Rng + ?Sized>(&self, x: &[f64], rng: &mut R, u: &mut [f64]) {
        debug_assert!(x.len() == self.state_dim() && u.len() == self.action_dim());
        self.mean(x, u);
        for (j, uj) in u.iter_mut().enumerate() {
            let z: f64 = StandardNormal.sample(rng);
            *uj += self.sigma[j] * z;
        }
    }

    fn log_prob(&self, x: &[f64], u: &[f64]) -> f64 {
        let n = self.ctrl.n;
        let mut mu = [0.0; MAX_JOINTS];
        self.mean(x, &mut mu[..n]);
        let mut q = 0.0;
        for j in 0..n {
            let e = u[j] - mu[j];
            q += e * e * self.inv_var[j];
        }
        -0.5 * q - self.log_norm
    }

    fn score(&self, x: &[f64], u: &[f64], psi: &mut [f64]) {
        debug_assert_eq!(psi.len(), self.theta.len());
        let (n, kb) = (self.ctrl.n, self.ctrl.dmp.n_basis());
        let k = self.ctrl.step_index(x);
        let mut s = [0.0; MAX_JOINTS];
        self.scaled_noise(x, u, &mut s);
        let (cy, cyd) = self.ctrl.dmp.weight_response(k);
        let (gb, gbd) = self.ctrl.dmp.goal_response(k);
        let learned = matches!(self.ctrl.goal, GoalParam::Learned);
        for j in 0..n {
            // a_j = (Kpᵀ s)_j, b_j = (Kdᵀ s)_j
            let (mut a, mut b) = (0.0, 0.0);
            for i in 0..n {
                a += self.ctrl.kp[i * n + j] * s[i];
                b += self.ctrl.kd[i * n + j] * s[i];
            }
            for (p, (c, cd)) in psi[j * kb..(j + 1) * kb].iter_mut().zip(cy.iter().zip(cyd)) {
                *p = a * c + b * cd;
            }
            if learned {
                psi[n * kb + j] = a * gb + b * gbd;
            }
        }
    }

    fn all_action_fisher(&self, x: &[f64], out: &mut [f64]) {
        let p = self.theta.len();
        debug_assert_eq!(out.len(), p * p);
        let (n, kb) = (self.ctrl.n, self.ctrl.dmp.n_basis());
        let k = self.ctrl.step_index(x);
        let (cy, cyd) = self.ctrl.dmp.weight_response(k);
        let (gb, gbd) = self.ctrl.dmp.goal_response(k);
        // the joint and the (position, velocity) response of parameter index `q`
        let resp = |q: usize| -> (usize, f64, f64) {
            if q < n * kb { (q / kb, cy[q % kb], cyd[q % kb]) } else { (q - n * kb, gb, gbd) }
        };
        // A = Kpᵀ S Kp, B = Kpᵀ S Kd, C = Kdᵀ S Kd (S = diag 1/σ²), N × N on the stack
        let (mut a, mut b, mut c) = (
            [[0.0; MAX_JOINTS]; MAX_JOINTS],
            [[0.0; MAX_JOINTS]; MAX_JOINTS],
            [[0.0; MAX_JOINTS]; MAX_JOINTS],
        );
        let (kp, kd) = (&self.ctrl.kp, &self.ctrl.kd);
        for j in 0..n {
            for l in 0..n {
                let (mut sa, mut sb, mut sc) = (0.0, 0.0, 0.0);
                for i in 0..n {
                    let iv = self.inv_var[i];
                    sa += kp[i * n + j] * iv * kp[i * n + l];
                    sb += kp[i * n + j] * iv * kd[i * n + l];
                    sc += kd[i * n + j] * iv * kd[i * n + l];
                }
                (a[j][l], b[j][l], c[j][l]) = (sa, sb, sc);
            }
        }
        for q in 0..p {
            let (j, r, rd) = resp(q);
            for s in 0..p {
                let (l, t, td) = resp(s);
                out[q * p + s] = r * t * a[j][l] + r * td * b[j][l] + rd * t * b[l][j] + rd * td * c[j][l];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::*;
    use proptest::prelude::*;
    use rand::RngExt;
    use rand_pcg::Pcg64;

    fn controller(n: usize, kb: usize, goal: GoalParam) -> PrimitiveController {
        let dmp = Dmp::new(DmpParams::with_basis(kb), 0.01, 100).unwrap();
        let q0: Vec<f64> = (0..n).map(|j| 0.3 - 0.2 * j as f64).collect();
        // coupled gains (a symmetric positive definite pattern), so every term of the score
        // and the Fisher matrix is exercised
        let kp: Vec<f64> =
            (0..n * n).map(|e| if e / n == e % n { 20.0 + 5.0 * (e / n) as f64 } else { 3.0 }).collect();
        let kd: Vec<f64> =
            (0..n * n).map(|e| if e / n == e % n { 2.0 + 0.5 * (e / n) as f64 } else { -0.4 }).collect();
        PrimitiveController::new(dmp, &q0, &kp, &kd, goal).unwrap()
    }

    /// A policy (N ≤ 3, K ≤ 4, learned or fixed goal), a state `[q, q̇, t]` and a noise.
    fn case() -> impl Strategy<Value = (PrimitivePolicy, Vec<f64>, Vec<f64>)> {
        (1usize..4, 1usize..5, any::<bool>(), 0u64..1_000_000).prop_map(|(n, kb, learned, seed)| {
            let mut rng = Pcg64::new(seed as u128, 99);
            let goal = if learned {
                GoalParam::Learned
            } else {
                GoalParam::Fixed((0..n).map(|j| 0.1 * j as f64).collect())
            };
            let ctrl = controller(n, kb, goal);
            let theta: Vec<f64> = (0..ctrl.num_params()).map(|_| rng.random_range(-1.0..1.0)).collect();
            let sigma: Vec<f64> = (0..n).map(|_| rng.random_range(0.2..2.0)).collect();
            let pi = PrimitivePolicy::new(ctrl, &theta, &sigma).unwrap();
            let mut x: Vec<f64> = (0..2 * n).map(|_| rng.random_range(-1.0..1.0)).collect();
            x.push(rng.random_range(0..=100) as f64 * 0.01);
            let z: Vec<f64> = (0..n).map(|_| rng.random_range(-2.5..2.5)).collect();
            (pi, x, z)
        })
    }

    fn action(pi: &PrimitivePolicy, x: &[f64], z: &[f64]) -> Vec<f64> {
        let mut u = vec![0.0; pi.action_dim()];
        pi.mean(x, &mut u);
        for j in 0..u.len() {
            u[j] += pi.sigmas()[j] * z[j];
        }
        u
    }

    fn fisher(pi: &PrimitivePolicy, x: &[f64]) -> Vec<f64> {
        let p = pi.num_params();
        let mut f = vec![0.0; p * p];
        pi.all_action_fisher(x, &mut f);
        f
    }

    proptest! {
        #[test]
        fn score_matches_finite_difference((pi, x, z) in case()) {
            let u = action(&pi, &x, &z);
            check_score_fd(&pi, &x, &u, 1e-6);
        }

        /// The precomputed affine response equals a direct integration for random weights,
        /// goals and starts.
        #[test]
        fn superposition_equals_direct_integration(kb in 1usize..12, seed in 0u64..1_000_000) {
            let dmp = Dmp::new(DmpParams::with_basis(kb), 0.01, 120).unwrap();
            let mut rng = Pcg64::new(seed as u128, 5);
            let w: Vec<f64> = (0..kb).map(|_| rng.random_range(-3.0..3.0)).collect();
            let (y0, g) = (rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0));
            let (mut y, mut yd) = (vec![0.0; 121], vec![0.0; 121]);
            dmp.integrate(y0, g, &w, &mut y, &mut yd);
            for k in 0..=120 {
                let (a, b) = dmp.desired(k, y0, g, &w);
                prop_assert!((a - y[k]).abs() <= 1e-12 * (1.0 + y[k].abs()), "y[{}]: {} vs {}", k, a, y[k]);
                prop_assert!((b - yd[k]).abs() <= 1e-11 * (1.0 + yd[k].abs()), "yd[{}]: {} vs {}", k, b, yd[k]);
            }
        }
    }

    /// Zero weights: the critically damped closed form `y = g + (y0 − g)(1 + ωt)e^{−ωt}`,
    /// `ẏ = (g − y0) ω² t e^{−ωt}`, `ω = αz/(2τ)`, to RK4's accuracy at `h = 1 ms`
    /// (`(ωh)⁴ ≈ 2·10⁻⁸` relative per unit time); it reaches the goal. A DMP with
    /// `βz = αz/4 · 1.05` (not critically damped) is caught.
    #[test]
    fn zero_weights_follow_the_critically_damped_solution_to_the_goal() {
        let p = DmpParams::with_basis(5);
        let dmp = Dmp::new(p, 0.01, 200).unwrap();
        let off = Dmp::new(DmpParams { beta_z: p.beta_z * 1.05, ..p }, 0.01, 200).unwrap();
        let (y0, g) = (0.4, -0.8);
        let w = [0.0; 5];
        let omega = p.alpha_z / (2.0 * p.duration);
        let (mut y, mut yd) = (vec![0.0; 201], vec![0.0; 201]);
        let (mut y2, mut yd2) = (vec![0.0; 201], vec![0.0; 201]);
        dmp.integrate(y0, g, &w, &mut y, &mut yd);
        off.integrate(y0, g, &w, &mut y2, &mut yd2);
        let mut off_err: f64 = 0.0;
        for k in 0..=200 {
            let t = k as f64 * 0.01;
            let e = (-omega * t).exp();
            let want = g + (y0 - g) * (1.0 + omega * t) * e;
            let want_d = (g - y0) * omega * omega * t * e;
            assert!((y[k] - want).abs() < 1e-7, "t = {t}: {} vs {want}", y[k]);
            assert!((yd[k] - want_d).abs() < 1e-6, "t = {t}: {} vs {want_d}", yd[k]);
            assert!((dmp.desired(k, y0, g, &w).0 - y[k]).abs() < 1e-12);
            off_err = off_err.max((y2[k] - want).abs());
        }
        assert!((y[200] - g).abs() < 1e-8, "end {} vs goal {g}", y[200]);
        assert!(off_err > 1e-3, "an under-damped DMP passed: {off_err}");
    }

    /// The phase is 0.01 at the end of the movement, and the weights act while it runs.
    #[test]
    fn the_phase_ends_at_one_percent_and_the_weights_shape_the_movement() {
        let p = DmpParams::default();
        assert!(((-p.alpha_x).exp() - 0.01).abs() < 1e-15);
        let dmp = Dmp::new(p, 0.01, 100).unwrap();
        assert!((dmp.centres()[0] - 1.0).abs() < 1e-15 && (dmp.centres()[9] - 0.01).abs() < 1e-12);
        // each unit weight moves the trajectory (the late ones less: f is proportional to x)
        let peaks: Vec<f64> = (0..10)
            .map(|i| (0..=100).map(|k| dmp.weight_response(k).0[i].abs()).fold(0.0, f64::max))
            .collect();
        assert!(peaks.iter().all(|&p| p > 1e-3) && peaks[0] > 0.05, "{peaks:?}");
        assert!(dmp.forcing(1.0, &[1.0; 10]) > 0.0 && dmp.forcing(0.0, &[1.0; 10]) == 0.0);
    }

    /// Monte Carlo with fixed seeds: `E[u] = μ`, `E[ψ] = 0` and `E[ψψᵀ] = F`, each entry
    /// within 5 standard errors of the sample (N = 40 000).
    #[test]
    fn monte_carlo_moments() {
        for (c, (n, kb, goal)) in
            [(1, 3, GoalParam::Learned), (2, 2, GoalParam::Learned), (3, 2, GoalParam::Fixed(vec![0.2; 3]))]
                .into_iter()
                .enumerate()
        {
            let ctrl = controller(n, kb, goal);
            let mut rng = Pcg64::new(0x5eed + c as u128, 3);
            let theta: Vec<f64> = (0..ctrl.num_params()).map(|_| rng.random_range(-1.0..1.0)).collect();
            let pi = PrimitivePolicy::new(ctrl, &theta, &vec![0.7; n]).unwrap();
            let p = pi.num_params();
            let mut x: Vec<f64> = (0..2 * n).map(|_| rng.random_range(-1.0..1.0)).collect();
            x.push(0.23);
            let mut mu = vec![0.0; n];
            pi.mean(&x, &mut mu);
            let (mut u, mut psi, mut outer) = (vec![0.0; n], vec![0.0; p], vec![0.0; p * p]);
            let (mut mu_m, mut psi_m, mut outer_m) = (MeanSe::new(n), MeanSe::new(p), MeanSe::new(p * p));
            for _ in 0..40_000 {
                pi.sample(&x, &mut rng, &mut u);
                pi.score(&x, &u, &mut psi);
                for a in 0..p {
                    for b in 0..p {
                        outer[a * p + b] = psi[a] * psi[b];
                    }
                }
                mu_m.push(&u);
                psi_m.push(&psi);
                outer_m.push(&outer);
            }
            mu_m.assert_matches(&mu, 5.0, 0.0, "E[u]");
            psi_m.assert_matches(&vec![0.0; p], 5.0, 0.0, "E[psi]");
            let f = fisher(&pi, &x);
            outer_m.assert_matches(&f, 5.0, 1e-12, "E[psi psi^T]");
            // power: a Fisher entry off by 10% is caught
            let mut wrong = f.clone();
            wrong[0] *= 1.1;
            assert!(std::panic::catch_unwind(|| outer_m.assert_matches(&wrong, 5.0, 1e-12, "F")).is_err());
        }
    }

    #[test]
    fn the_mean_is_the_pd_torque_on_the_tabulated_trajectory() {
        let ctrl = controller(2, 3, GoalParam::Learned);
        let theta = [0.5, -0.2, 0.1, 0.0, 0.3, -0.4, 0.25, -0.1];
        let pi = PrimitivePolicy::new(ctrl.clone(), &theta, &[0.5, 0.5]).unwrap();
        let x = [0.1, -0.2, 0.3, 0.4, 0.37];
        let (mut y, mut yd) = ([0.0; 2], [0.0; 2]);
        ctrl.desired(&theta, 37, &mut y, &mut yd);
        // the direct integration of joint 1's DMP
        let (mut yy, mut yyd) = (vec![0.0; 101], vec![0.0; 101]);
        ctrl.dmp().integrate(ctrl.q0()[1], ctrl.q0()[1] - 0.1, &theta[3..6], &mut yy, &mut yyd);
        assert!((yy[37] - y[1]).abs() < 1e-12 && (yyd[37] - yd[1]).abs() < 1e-11);
        let mut mu = [0.0; 2];
        pi.mean(&x, &mut mu);
        let (kp, kd) = ctrl.gains();
        for i in 0..2 {
            let want: f64 =
                (0..2).map(|j| kp[i * 2 + j] * (y[j] - x[j]) + kd[i * 2 + j] * (yd[j] - x[2 + j])).sum();
            assert!((mu[i] - want).abs() < 1e-12);
        }
        assert_eq!(ctrl.step_index(&[0.0, 0.0, 0.0, 0.0, 5.0]), 100);
        assert_eq!(ctrl.step_index(&[0.0, 0.0, 0.0, 0.0, -1.0]), 0);
    }

    #[test]
    fn invalid_arguments_are_typed_errors() {
        use PolicyError::*;
        for (bad, name) in [
            (DmpParams { n_basis: 0, ..DmpParams::default() }, "n_basis"),
            (DmpParams { alpha_z: 0.0, ..DmpParams::default() }, "alpha_z"),
            (DmpParams { beta_z: f64::NAN, ..DmpParams::default() }, "beta_z"),
            (DmpParams { alpha_x: -1.0, ..DmpParams::default() }, "alpha_x"),
            (DmpParams { duration: 0.0, ..DmpParams::default() }, "duration"),
        ] {
            assert!(matches!(Dmp::new(bad, 0.01, 10), Err(InvalidArgument { name: n, .. }) if n == name));
        }
        assert!(matches!(Dmp::new(DmpParams::default(), 0.0, 10), Err(InvalidArgument { name: "dt", .. })));
        assert!(matches!(
            Dmp::new(DmpParams::default(), 0.01, 0),
            Err(InvalidArgument { name: "horizon", .. })
        ));
        let dmp = Dmp::new(DmpParams::with_basis(2), 0.01, 10).unwrap();
        let new = |q0: &[f64], kp: &[f64], kd: &[f64], goal| {
            PrimitiveController::new(dmp.clone(), q0, kp, kd, goal)
        };
        assert!(matches!(new(&[], &[], &[], GoalParam::Learned), Err(InvalidArgument { name: "q0", .. })));
        assert!(matches!(
            new(&[0.0; 17], &[], &[], GoalParam::Learned),
            Err(InvalidArgument { name: "q0", .. })
        ));
        assert_eq!(
            new(&[0.0], &[1.0, 2.0], &[1.0], GoalParam::Learned),
            Err(WrongLength { what: "kp", expected: 1, found: 2 })
        );
        assert_eq!(
            new(&[0.0], &[1.0], &[f64::NAN], GoalParam::Learned),
            Err(NonFinite { what: "kd", index: 0 })
        );
        assert_eq!(
            new(&[f64::NAN], &[1.0], &[1.0], GoalParam::Learned),
            Err(NonFinite { what: "q0", index: 0 })
        );
        assert_eq!(
            new(&[0.0], &[1.0], &[1.0], GoalParam::Fixed(vec![])),
            Err(WrongLength { what: "goal offsets", expected: 1, found: 0 })
        );
        let (kp, kd) = PrimitiveController::diagonal(&[1.0; 2], &[1.0; 2]);
        assert_eq!(kp, [1.0, 0.0, 0.0, 1.0]);
        let ctrl = new(&[0.0, 0.1], &kp, &kd, GoalParam::Learned).unwrap();
        assert_eq!(ctrl.num_params(), 6);
        assert_eq!(
            PrimitivePolicy::new(ctrl.clone(), &[0.0; 6], &[0.5, 0.0]),
            Err(NonPositiveSigma { index: 1, value: 0.0 })
        );
        assert_eq!(
            PrimitivePolicy::new(ctrl.clone(), &[0.0; 6], &[0.5]),
            Err(WrongLength { what: "sigma", expected: 2, found: 1 })
        );
        let mut pi = PrimitivePolicy::new(ctrl, &[0.0; 6], &[0.5, 0.5]).unwrap();
        let before = pi.clone();
        assert_eq!(pi.set_params(&[0.0; 5]), Err(WrongLength { what: "theta", expected: 6, found: 5 }));
        assert_eq!(
            pi.set_params(&[0.0, 0.0, f64::NAN, 0.0, 0.0, 0.0]),
            Err(NonFinite { what: "theta", index: 2 })
        );
        assert_eq!(pi, before);
        pi.set_params(&[0.1; 6]).unwrap();
        assert_eq!(pi.params(), &[0.1; 6]);
    }
}
