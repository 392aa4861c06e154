//! An N-link planar arm (N = 1…[`MAX_LINKS`]), torque-controlled, and its reaching tasks.
//!
//! # Model
//!
//! `N` rigid, massless links of lengths `l_1…l_N` in a vertical (or horizontal) plane, joint
//! `i` at the proximal end of link `i`, joint 1 at the origin. All mass is **point masses at
//! the link ends**: `m_i` sits at the distal end of link `i` (the end effector carries
//! `m_N`). Joint angles `q_i` are relative (`q_i` is link `i`'s angle against link `i − 1`,
//! `q_1` against the `+x` axis); the absolute angle of link `j` is `φ_j = Σ_{i≤j} q_i`,
//! i.e. `φ = L q` with `L` the lower-triangular matrix of ones. Gravity `g ≥ 0` points along
//! `−y` (`g = 0`, the default, is an arm moving in a horizontal plane). Each joint has a
//! viscous damping `d_i ≥ 0` and a motor torque `τ_i`.
//!
//! # Equations of motion (Lagrange)
//!
//! Mass `i` is at `p_i = Σ_{j≤i} l_j e_j`, `e_j = (cos φ_j, sin φ_j)`, so
//! `ṗ_i = Σ_{j≤i} l_j φ̇_j e_j^⊥` with `e_j^⊥ = (−sin φ_j, cos φ_j)` and `e_j^⊥ · e_k^⊥ =
//! cos(φ_j − φ_k)`. With `μ_j = Σ_{i≥j} m_i` (the mass beyond joint `j`):
//!
//! ```text
//! T = ½ Σ_i m_i |ṗ_i|² = ½ φ̇ᵀ H(φ) φ̇,   H_jk = μ_max(j,k) l_j l_k cos(φ_j − φ_k)
//! V = g Σ_i m_i (p_i)_y = g Σ_j μ_j l_j sin φ_j
//! ```
//!
//! Lagrange's equations in the absolute angles, with `∂H_jk/∂φ_j = −S_jk`,
//! `S_jk = μ_max(j,k) l_j l_k sin(φ_j − φ_k)`:
//!
//! ```text
//! d/dt ∂T/∂φ̇_j − ∂T/∂φ_j = Σ_k H_jk φ̈_k − Σ_k S_jk (φ̇_j − φ̇_k) φ̇_k + Σ_k S_jk φ̇_j φ̇_k
//!                         = Σ_k H_jk φ̈_k + Σ_k S_jk φ̇_k²
//! H(φ) φ̈ + S(φ) φ̇² + G(φ) = Q,   G_j = g μ_j l_j cos φ_j
//! ```
//!
//! (`φ̇²` elementwise). The joint torques do virtual work `Σ_i (τ_i − d_i q̇_i) δq_i` and
//! `δq_i = δφ_i − δφ_{i−1}`, so the generalized force on `φ_j` is
//! `Q_j = (τ_j − d_j q̇_j) − (τ_{j+1} − d_{j+1} q̇_{j+1})` (`τ_{N+1} = 0`), i.e.
//! `Q = L^{−T}(τ − D q̇)`. Multiplying by `Lᵀ` gives the joint-space form of the issue,
//!
//! ```text
//! M(q) q̈ + C(q, q̇) q̇ + g(q) + D q̇ = τ,   M = Lᵀ H L,  C(q, q̇) q̇ = Lᵀ S φ̇²,  g(q) = Lᵀ G,
//! ```
//!
//! with `M` symmetric positive definite (`q̇ᵀMq̇ = Σ_i m_i |ṗ_i|² > 0` for `q̇ ≠ 0`, masses
//! positive) and the power balance `dE/dt = q̇ᵀ(τ − D q̇)` for `E = T + V`.
//!
//! [`PlanarArm::forward_dynamics`] solves `H φ̈ = L^{−T}(τ − Dq̇) − S φ̇² − G` by a Cholesky
//! factorization on fixed `N ≤ 10` stack arrays (`O(N³/6)` flops, no allocation, no kernel
//! call) and returns `q̈ = L^{−1} φ̈` (`q̈_j = φ̈_j − φ̈_{j−1}`).
//!
//! # Integration
//!
//! The control period is `dt` ([`ArmParams::dt`], default 0.01 s, 100 Hz); the torque is held
//! constant over it (zero-order hold) and the state `(q, q̇)` advances by `substeps` classical
//! fourth-order Runge–Kutta steps of `h = dt/substeps` ([`PlanarArm::step_rk4`]; default 4
//! substeps for N ≤ 5, a 400 Hz integration rate, and 8 for N ≥ 6, 800 Hz: the light distal
//! links of a long arm make it stiffer).
//!
//! # Tasks
//!
//! [`ReachingTask`] is the arm as an episodic [`Environment`]: state `[q (N), q̇ (N), t]`
//! (`t` the elapsed time in seconds), action the joint torques `τ (N)`, a fixed horizon of
//! `horizon` control steps, reward per step `−c‖τ‖²dt`, plus `−‖ee − target‖²` at the last
//! step and, with a [`ViaPoint`], `−weight·‖ee − point‖²` at the via-point's step. A
//! divergence (non-finite state or action, or `|q̇_i| > max_speed`) ends the episode with the
//! reward `−DIVERGENCE_PENALTY` and a state [`ReachingTask::diverged`] recognizes; the task
//! never produces NaN.

use crate::environment::{Environment, Step};
use crate::error::EnvError;
use rand::Rng;

/// The largest number of links (the stack buffers' size).
pub const MAX_LINKS: usize = 10;

/// The reward of the step at which an episode diverges (it replaces that step's cost): a
/// finite failure, 250 times the worst squared miss `(2 m)²` of the default 1 m arm, so a
/// diverging episode is worse than any regular one of the default tasks.
pub const DIVERGENCE_PENALTY: f64 = 1000.0;

/// The time entry of a state after a divergence ([`ReachingTask::diverged`]).
const DIVERGED_TIME: f64 = -1.0;

macro_rules! indexed_names {
    ($name:literal) => {
        [
            concat!($name, "[0]"),
            concat!($name, "[1]"),
            concat!($name, "[2]"),
            concat!($name, "[3]"),
            concat!($name, "[4]"),
            concat!($name, "[5]"),
            concat!($name, "[6]"),
            concat!($name, "[7]"),
            concat!($name, "[8]"),
            concat!($name, "[9]"),
        ]
    };
}
const MASS_NAMES: [&str; MAX_LINKS] = indexed_names!("masses");
const LENGTH_NAMES: [&str; MAX_LINKS] = indexed_names!("lengths");
const DAMPING_NAMES: [&str; MAX_LINKS] = indexed_names!("damping");
const Q0_NAMES: [&str; MAX_LINKS] = indexed_names!("q0");

/// Physical and numerical parameters of a [`PlanarArm`] (module docs for the model).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmParams {
    /// Point mass at the distal end of each link, kg (> 0). Its length is the number of links.
    pub masses: Vec<f64>,
    /// Link lengths, m (> 0), one per link.
    pub lengths: Vec<f64>,
    /// Viscous joint damping `d_i`, N·m·s/rad (≥ 0), one per joint.
    pub damping: Vec<f64>,
    /// Gravity along `−y`, m/s² (≥ 0; 0 for a horizontal plane).
    pub gravity: f64,
    /// The control period, s (> 0): the torque is held over it.
    pub dt: f64,
    /// RK4 steps per control period (≥ 1).
    pub substeps: usize,
    /// Divergence bound on every `|q̇_i|`, rad/s (> 0).
    pub max_speed: f64,
}

impl ArmParams {
    /// `n` links splitting a total mass of 1 kg and a total length of 1 m equally, damping
    /// `0.01/n` N·m·s/rad per joint, no gravity (a horizontal plane), `dt = 0.01 s` (100 Hz
    /// control), 4 RK4 substeps for `n ≤ 5` (400 Hz integration) and 8 for `n ≥ 6` (800 Hz),
    /// `max_speed = 100 rad/s`.
    ///
    /// An `n` outside `1..=MAX_LINKS` gives parameters that [`PlanarArm::new`] refuses.
    pub fn uniform(n_links: usize) -> Self {
        let n = n_links.max(1) as f64;
        Self {
            masses: vec![1.0 / n; n_links],
            lengths: vec![1.0 / n; n_links],
            damping: vec![0.01 / n; n_links],
            gravity: 0.0,
            dt: 0.01,
            substeps: if n_links <= 5 { 4 } else { 8 },
            max_speed: 100.0,
        }
    }

    /// Checks every parameter (errors name it, e.g. `masses[2]`).
    pub fn validate(&self) -> Result<(), EnvError> {
        let n = self.masses.len();
        if n == 0 || n > MAX_LINKS {
            return Err(EnvError::InvalidParameter {
                name: "n_links",
                reason: format!(
                    "an arm has 1..={MAX_LINKS} links, got {n:?} (the length of masses, lengths and damping)"
                ),
            });
        }
        for (what, v) in [("lengths", &self.lengths), ("damping", &self.damping)] {
            if v.len() != n {
                return Err(EnvError::DimensionMismatch {
                    what,
                    expected: format!("{n} (one per link, as masses)"),
                    found: v.len().to_string(),
                });
            }
        }
        for i in 0..n {
            check_entry(MASS_NAMES[i], self.masses[i], true)?;
            check_entry(LENGTH_NAMES[i], self.lengths[i], true)?;
            check_entry(DAMPING_NAMES[i], self.damping[i], false)?;
        }
        check_entry("gravity", self.gravity, false)?;
        check_entry("dt", self.dt, true)?;
        check_entry("max_speed", self.max_speed, true)?;
        if self.substeps == 0 {
            return Err(EnvError::InvalidParameter { name: "substeps", reason: "must be at least 1".into() });
        }
        Ok(())
    }
}

/// Finite and `> 0` (`strict`) or `≥ 0`.
fn check_entry(name: &'static str, v: f64, strict: bool) -> Result<(), EnvError> {
    if !v.is_finite() {
        return Err(EnvError::NonFinite { what: name });
    }
    if (strict && v <= 0.0) || v < 0.0 {
        let rel = if strict { "> 0" } else { ">= 0" };
        return Err(EnvError::InvalidParameter { name, reason: format!("must be {rel}, got {v:?}") });
    }
    Ok(())
}

/// The N-link planar arm (module docs for the model and its derivation).
///
/// ```
/// use nac_env::{ArmParams, PlanarArm};
/// let arm = PlanarArm::new(ArmParams::uniform(2)).unwrap();
/// let (mut q, mut qd) = ([0.3, 0.5], [1.0, -0.5]);
/// let e0 = arm.energy(&q, &qd);
/// arm.step_rk4(&mut q, &mut qd, &[0.0, 0.0]); // one control period without torque
/// assert!(arm.energy(&q, &qd) < e0); // the joints are damped
/// let ee = arm.end_effector(&[0.0, 0.0]);
/// assert!((ee[0] - 1.0).abs() < 1e-15 && ee[1].abs() < 1e-15); // stretched along +x: 1 m
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct PlanarArm {
    params: ArmParams,
    n: usize,
    m: [f64; MAX_LINKS],
    l: [f64; MAX_LINKS],
    d: [f64; MAX_LINKS],
    /// `μ_j = Σ_{i≥j} m_i`.
    mu: [f64; MAX_LINKS],
    /// `μ_max(j,k) l_j l_k` (the coefficients of `H` and `S`).
    mll: [[f64; MAX_LINKS]; MAX_LINKS],
    /// `μ_max(j,k) l_k`.
    ml: [[f64; MAX_LINKS]; MAX_LINKS],
    /// `g μ_j l_j`.
    gml: [f64; MAX_LINKS],
    /// `+1`; `−1` only in the fault-injection tests (a wrong sign of the Coriolis term).
    coriolis_sign: f64,
}

/// `sin φ_j`, `cos φ_j` and `φ̇_j` of the absolute link angles.
struct Absolute {
    s: [f64; MAX_LINKS],
    c: [f64; MAX_LINKS],
    w: [f64; MAX_LINKS],
}

/// `by_links!(n, go)` runs `go!(N)` for the number of links `n` as a literal `N = 1 … 10`
/// (`n` is checked to lie there at construction; anything else runs `go!(10)`), so each
/// size gets its own const-generic code.
macro_rules! by_links {
    ($n:expr, $go:ident) => {
        match $n {
            1 => $go!(1),
            2 => $go!(2),
            3 => $go!(3),
            4 => $go!(4),
            5 => $go!(5),
            6 => $go!(6),
            7 => $go!(7),
            8 => $go!(8),
            9 => $go!(9),
            _ => $go!(10),
        }
    };
}

impl PlanarArm {
    /// Validates the parameters ([`ArmParams::validate`]).
    pub fn new(params: ArmParams) -> Result<Self, EnvError> {
        params.validate()?;
        let n = params.masses.len();
        let (mut m, mut l, mut d, mut mu) =
            ([0.0; MAX_LINKS], [0.0; MAX_LINKS], [0.0; MAX_LINKS], [0.0; MAX_LINKS]);
        m[..n].copy_from_slice(&params.masses);
        l[..n].copy_from_slice(&params.lengths);
        d[..n].copy_from_slice(&params.damping);
        let mut acc = 0.0;
        for j in (0..n).rev() {
            acc += m[j];
            mu[j] = acc;
        }
        let (mut mll, mut ml, mut gml) =
            ([[0.0; MAX_LINKS]; MAX_LINKS], [[0.0; MAX_LINKS]; MAX_LINKS], [0.0; MAX_LINKS]);
        for j in 0..n {
            for k in 0..n {
                ml[j][k] = mu[j.max(k)] * l[k];
                mll[j][k] = l[j] * ml[j][k];
            }
            gml[j] = params.gravity * mu[j] * l[j];
        }
        Ok(Self { params, n, m, l, d, mu, mll, ml, gml, coriolis_sign: 1.0 })
    }

    /// The faulty variant of the fault-injection tests: the Coriolis/centrifugal term with
    /// the wrong sign.
    #[cfg(test)]
    fn with_wrong_coriolis_sign(mut self) -> Self {
        self.coriolis_sign = -1.0;
        self
    }

    /// The parameters.
    pub fn params(&self) -> &ArmParams {
        &self.params
    }

    /// Number of links `N`.
    pub fn n_links(&self) -> usize {
        self.n
    }

    /// Total length `Σ l_i`, the reach.
    pub fn reach(&self) -> f64 {
        self.l[..self.n].iter().sum()
    }

    fn absolute(&self, q: &[f64], qd: &[f64]) -> Absolute {
        let (mut s, mut c, mut w) = ([0.0; MAX_LINKS], [0.0; MAX_LINKS], [0.0; MAX_LINKS]);
        let (mut phi, mut om) = (0.0, 0.0);
        for j in 0..self.n {
            phi += q[j];
            om += qd[j];
            (s[j], c[j]) = phi.sin_cos();
            w[j] = om;
        }
        Absolute { s, c, w }
    }

    /// The joint-space mass matrix `M(q) = Lᵀ H(Lq) L`, row-major `N × N`, into `out`
    /// (length `N²`).
    pub fn mass_matrix(&self, q: &[f64], out: &mut [f64]) {
        let n = self.n;
        assert!(q.len() == n && out.len() == n * n, "PlanarArm::mass_matrix: q needs length N, out N²");
        let a = self.absolute(q, q);
        // M_ab = Σ_{j≥a} Σ_{k≥b} H_jk: suffix sums over both indices
        let mut h = [[0.0; MAX_LINKS]; MAX_LINKS];
        for j in 0..n {
            for k in 0..n {
                h[j][k] = self.mu[j.max(k)] * self.l[j] * self.l[k] * (a.c[j] * a.c[k] + a.s[j] * a.s[k]);
            }
        }
        for j in (0..n).rev() {
            for k in (0..n).rev() {
                let below = if j + 1 < n { h[j + 1][k] } else { 0.0 };
                h[j][k] += below;
            }
        }
        for j in 0..n {
            for k in (0..n).rev() {
                let right = if k + 1 < n { h[j][k + 1] } else { 0.0 };
                h[j][k] += right;
            }
        }
        for j in 0..n {
            for k in 0..n {
                out[j * n + k] = h[j][k];
            }
        }
    }

    /// Kinetic plus potential energy `E = ½ q̇ᵀM(q)q̇ + V(q)` (J; `V = 0` at `y = 0`).
    pub fn energy(&self, q: &[f64], qd: &[f64]) -> f64 {
        let n = self.n;
        let a = self.absolute(q, qd);
        let mut t = 0.0;
        for j in 0..n {
            for k in 0..n {
                let h = self.mu[j.max(k)] * self.l[j] * self.l[k] * (a.c[j] * a.c[k] + a.s[j] * a.s[k]);
                t += h * a.w[j] * a.w[k];
            }
        }
        let v: f64 = (0..n).map(|j| self.mu[j] * self.l[j] * a.s[j]).sum();
        0.5 * t + self.params.gravity * v
    }

    /// The end effector's position `p_N`.
    pub fn end_effector(&self, q: &[f64]) -> [f64; 2] {
        let (mut x, mut y, mut phi) = (0.0, 0.0, 0.0);
        for j in 0..self.n {
            phi += q[j];
            let (s, c) = phi.sin_cos();
            x += self.l[j] * c;
            y += self.l[j] * s;
        }
        [x, y]
    }

    /// The base and every link end `p_0 = 0, p_1, …, p_N` (for drawing) into `out`
    /// (length `N + 1`).
    pub fn joint_positions(&self, q: &[f64], out: &mut [[f64; 2]]) {
        assert!(out.len() == self.n + 1, "PlanarArm::joint_positions: out needs length N + 1");
        let (mut x, mut y, mut phi) = (0.0, 0.0, 0.0);
        out[0] = [0.0, 0.0];
        for j in 0..self.n {
            phi += q[j];
            let (s, c) = phi.sin_cos();
            x += self.l[j] * c;
            y += self.l[j] * s;
            out[j + 1] = [x, y];
        }
    }

    /// The joint accelerations `q̈ = M(q)⁻¹(τ − C(q, q̇)q̇ − g(q) − Dq̇)` into `qdd` (module
    /// docs). Slices of length `N`; no allocation.
    pub fn forward_dynamics(&self, q: &[f64], qd: &[f64], tau: &[f64], qdd: &mut [f64]) {
        macro_rules! go {
            ($n:literal) => {{
                let out = self.fd::<$n>(arr(q), arr(qd), arr(tau));
                qdd[..$n].copy_from_slice(&out);
            }};
        }
        by_links!(self.n, go)
    }

    /// The forward dynamics for `N` links on fixed-size arrays (the hot loop: sizes known to
    /// the compiler, nothing zeroed beyond `N`).
    #[inline(always)]
    fn fd<const N: usize>(&self, q: [f64; N], qd: [f64; N], tau: [f64; N]) -> [f64; N] {
        let (mut s, mut c, mut w) = ([0.0; N], [0.0; N], [0.0; N]);
        let (mut phi, mut om) = (0.0, 0.0);
        for j in 0..N {
            phi += q[j];
            om += qd[j];
            (s[j], c[j]) = phi.sin_cos();
            w[j] = om;
        }
        // rhs = L^{-T}(τ − Dq̇) − S φ̇² − G
        let mut rhs = [0.0; N];
        let mut next = 0.0;
        for j in (0..N).rev() {
            let here = tau[j] - self.d[j] * qd[j];
            rhs[j] = here - next;
            next = here;
        }
        // lower triangle of H, and the Coriolis/centrifugal sums
        // Σ_k μ_max(j,k) l_j l_k sin(φ_j − φ_k) φ̇_k² = l_j (s_j A_j − c_j B_j),
        // A_j = Σ_k μ_max(j,k) l_k φ̇_k² c_k, B_j = Σ_k μ_max(j,k) l_k φ̇_k² s_k
        let mut h = [[0.0; N]; N];
        let (mut w2c, mut w2s) = ([0.0; N], [0.0; N]);
        for k in 0..N {
            let w2 = w[k] * w[k];
            w2c[k] = w2 * c[k];
            w2s[k] = w2 * s[k];
        }
        for j in 0..N {
            let (mut aj, mut bj) = (0.0, 0.0);
            let ml = &self.ml[j];
            for k in 0..N {
                aj += ml[k] * w2c[k];
                bj += ml[k] * w2s[k];
            }
            let mll = &self.mll[j];
            for k in 0..=j {
                h[j][k] = mll[k] * (c[j] * c[k] + s[j] * s[k]);
            }
            let cor = self.l[j] * (s[j] * aj - c[j] * bj);
            rhs[j] -= self.coriolis_sign * cor + self.gml[j] * c[j];
        }
        let phidd = cholesky_solve_n(&mut h, rhs);
        let mut qdd = [0.0; N];
        let mut prev = 0.0;
        for j in 0..N {
            qdd[j] = phidd[j] - prev;
            prev = phidd[j];
        }
        qdd
    }

    /// One control period: `substeps` RK4 steps of `h = dt/substeps` with the torque `tau`
    /// held constant, updating `q` and `qd` in place. No allocation.
    pub fn step_rk4(&self, q: &mut [f64], qd: &mut [f64], tau: &[f64]) {
        macro_rules! go {
            ($n:literal) => {
                self.rk4::<$n>(q, qd, tau)
            };
        }
        by_links!(self.n, go)
    }

    fn rk4<const N: usize>(&self, q: &mut [f64], qd: &mut [f64], tau: &[f64]) {
        let h = self.params.dt / self.params.substeps as f64;
        let (mut yq, mut yv, t): ([f64; N], [f64; N], [f64; N]) = (arr(q), arr(qd), arr(tau));
        let add =
            |a: &[f64; N], b: &[f64; N], f: f64| -> [f64; N] { std::array::from_fn(|i| a[i] + f * b[i]) };
        for _ in 0..self.params.substeps {
            let k1q = yv;
            let k1v = self.fd::<N>(yq, yv, t);
            let (q2, v2) = (add(&yq, &k1q, 0.5 * h), add(&yv, &k1v, 0.5 * h));
            let k2q = v2;
            let k2v = self.fd::<N>(q2, v2, t);
            let (q3, v3) = (add(&yq, &k2q, 0.5 * h), add(&yv, &k2v, 0.5 * h));
            let k3q = v3;
            let k3v = self.fd::<N>(q3, v3, t);
            let (q4, v4) = (add(&yq, &k3q, h), add(&yv, &k3v, h));
            let k4q = v4;
            let k4v = self.fd::<N>(q4, v4, t);
            for i in 0..N {
                yq[i] += h / 6.0 * (k1q[i] + 2.0 * k2q[i] + 2.0 * k3q[i] + k4q[i]);
                yv[i] += h / 6.0 * (k1v[i] + 2.0 * k2v[i] + 2.0 * k3v[i] + k4v[i]);
            }
        }
        q[..N].copy_from_slice(&yq);
        qd[..N].copy_from_slice(&yv);
    }
}

/// The first `N` entries of `v` as an array.
#[inline(always)]
fn arr<const N: usize>(v: &[f64]) -> [f64; N] {
    std::array::from_fn(|i| v[i])
}

/// Solves `A x = b` for the symmetric positive definite `A` whose lower triangle is in `a`
/// (overwritten by its Cholesky factor), on arrays of the exact size. A non-positive pivot
/// (only for non-finite inputs) gives non-finite output, which the task reports as a
/// divergence.
#[inline(always)]
fn cholesky_solve_n<const N: usize>(a: &mut [[f64; N]; N], mut b: [f64; N]) -> [f64; N] {
    for j in 0..N {
        let mut d = a[j][j];
        for k in 0..j {
            d -= a[j][k] * a[j][k];
        }
        let d = d.sqrt();
        a[j][j] = d;
        let inv = 1.0 / d;
        for i in j + 1..N {
            let mut s = a[i][j];
            for k in 0..j {
                s -= a[i][k] * a[j][k];
            }
            a[i][j] = s * inv;
        }
    }
    for i in 0..N {
        let mut s = b[i];
        for k in 0..i {
            s -= a[i][k] * b[k];
        }
        b[i] = s / a[i][i];
    }
    for i in (0..N).rev() {
        let mut s = b[i];
        for k in i + 1..N {
            s -= a[k][i] * b[k];
        }
        b[i] = s / a[i][i];
    }
    b
}

/// A via-point: `−weight·‖ee − point‖²` is added to the reward when the state reaches time
/// `step·dt` (after control step `step − 1`), `1 ≤ step ≤ horizon`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ViaPoint {
    /// The point, m (within reach).
    pub point: [f64; 2],
    /// The control step at whose end it is scored (`1..=horizon`).
    pub step: usize,
    /// The weight (≥ 0).
    pub weight: f64,
}

/// Parameters of a [`ReachingTask`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReachParams {
    /// The arm.
    pub arm: ArmParams,
    /// Start joint angles (length `N`); the start velocity is zero.
    pub q0: Vec<f64>,
    /// The target of the end effector, m (`‖target‖ ≤ Σ lengths`).
    pub target: [f64; 2],
    /// The number of control steps of an episode (≥ 1).
    pub horizon: usize,
    /// `c ≥ 0` of the control cost `c‖τ‖²dt` per step.
    pub control_cost: f64,
    /// An optional via-point (the second task).
    pub via_point: Option<ViaPoint>,
}

impl ReachParams {
    /// The reaching task of `n` links: [`ArmParams::uniform`], start `q0 = [π/4, 0, …, 0]`
    /// (the arm stretched at 45°, end effector at `(0.707, 0.707)`), target `(0, 0.8)` (a
    /// bent arm, 0.71 m from the start), 100 control steps (1 s at 100 Hz), `c = 10⁻³`.
    pub fn reaching(n_links: usize) -> Self {
        let mut q0 = vec![0.0; n_links];
        if let Some(first) = q0.first_mut() {
            *first = std::f64::consts::FRAC_PI_4;
        }
        Self {
            arm: ArmParams::uniform(n_links),
            q0,
            target: [0.0, 0.8],
            horizon: 100,
            control_cost: 1e-3,
            via_point: None,
        }
    }

    /// [`reaching`](Self::reaching) plus a via-point `(0.6, 0.6)` scored at step 50 (0.5 s)
    /// with weight 1: the end effector has to pass it on the way to the target.
    pub fn via_point(n_links: usize) -> Self {
        Self {
            via_point: Some(ViaPoint { point: [0.6, 0.6], step: 50, weight: 1.0 }),
            ..Self::reaching(n_links)
        }
    }
}

/// The arm reaching for a target in a fixed number of control steps (module docs).
///
/// State `[q (N), q̇ (N), t]`, action `τ (N)`. `discount() = 1`: a finite-horizon episodic
/// task whose objective is the undiscounted sum of rewards over `horizon` steps; learners
/// roll it out with `Horizon::Fixed(horizon)` (the episode terminates at `horizon` anyway).
///
/// ```
/// use nac_env::{Environment, ReachParams, ReachingTask};
/// use nac_env::Pcg64;
/// let task = ReachingTask::new(ReachParams::reaching(2)).unwrap();
/// let mut rng = Pcg64::new(1, 1);
/// let (mut x, mut x_next) = (vec![0.0; 5], vec![0.0; 5]);
/// task.reset(&mut rng, &mut x);
/// let mut ret = 0.0;
/// loop {
///     let st = task.step(&x, &[0.0, 0.0], &mut rng, &mut x_next); // no torque: the arm rests
///     ret += st.reward;
///     std::mem::swap(&mut x, &mut x_next);
///     if st.terminated { break; }
/// }
/// let miss = task.distance_to_target(&x);
/// assert!((ret + miss * miss).abs() < 1e-12 && !task.diverged(&x));
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct ReachingTask {
    params: ReachParams,
    arm: PlanarArm,
}

impl ReachingTask {
    /// Validates the arm, `q0` (length `N`, finite), the target and via-point (finite, within
    /// reach `Σ l_i`), `horizon ≥ 1`, `control_cost ≥ 0`, the via-point's step in
    /// `1..=horizon` and weight `≥ 0`.
    pub fn new(params: ReachParams) -> Result<Self, EnvError> {
        let arm = PlanarArm::new(params.arm.clone())?;
        let n = arm.n_links();
        if params.q0.len() != n {
            return Err(EnvError::DimensionMismatch {
                what: "q0",
                expected: format!("{n} (one angle per link)"),
                found: params.q0.len().to_string(),
            });
        }
        for (i, &v) in params.q0.iter().enumerate() {
            if !v.is_finite() {
                return Err(EnvError::NonFinite { what: Q0_NAMES[i] });
            }
        }
        let reach = arm.reach();
        let check_point = |name: &'static str, p: [f64; 2]| -> Result<(), EnvError> {
            if !(p[0].is_finite() && p[1].is_finite()) {
                return Err(EnvError::NonFinite { what: name });
            }
            let r = p[0].hypot(p[1]);
            if r > reach {
                return Err(EnvError::InvalidParameter {
                    name,
                    reason: format!("{p:?} is {r} m from the base, out of the arm's reach {reach} m"),
                });
            }
            Ok(())
        };
        check_point("target", params.target)?;
        if params.horizon == 0 {
            return Err(EnvError::InvalidParameter {
                name: "horizon",
                reason: "must be at least 1 step".into(),
            });
        }
        check_entry("control_cost", params.control_cost, false)?;
        if let Some(v) = params.via_point {
            check_point("via_point.point", v.point)?;
            if v.step == 0 || v.step > params.horizon {
                return Err(EnvError::InvalidParameter {
                    name: "via_point.step",
                    reason: format!("must be in 1..={}, got {}", params.horizon, v.step),
                });
            }
            check_entry("via_point.weight", v.weight, false)?;
        }
        Ok(Self { params, arm })
    }

    /// The parameters.
    pub fn params(&self) -> &ReachParams {
        &self.params
    }

    /// The arm.
    pub fn arm(&self) -> &PlanarArm {
        &self.arm
    }

    /// Number of links `N`.
    pub fn n_links(&self) -> usize {
        self.arm.n
    }

    /// The horizon in control steps.
    pub fn horizon(&self) -> usize {
        self.params.horizon
    }

    /// Whether `x` is the terminal state of a diverged episode.
    pub fn diverged(&self, x: &[f64]) -> bool {
        x[2 * self.arm.n] < 0.0
    }

    /// The control step index `k` of a state (`t = k·dt`).
    pub fn step_index(&self, x: &[f64]) -> usize {
        let t = x[2 * self.arm.n];
        if t <= 0.0 { 0 } else { (t / self.params.arm.dt).round() as usize }
    }

    /// `‖ee(q) − target‖` of a state.
    pub fn distance_to_target(&self, x: &[f64]) -> f64 {
        let ee = self.arm.end_effector(&x[..self.arm.n]);
        (ee[0] - self.params.target[0]).hypot(ee[1] - self.params.target[1])
    }

    /// The start state `[q0, 0, 0]` into `x` (no randomness).
    pub fn start(&self, x: &mut [f64]) {
        let n = self.arm.n;
        x[..n].copy_from_slice(&self.params.q0);
        x[n..].fill(0.0);
    }
}

impl Environment for ReachingTask {
    fn state_dim(&self) -> usize {
        2 * self.arm.n + 1
    }

    fn action_dim(&self) -> usize {
        self.arm.n
    }

    /// `1`: the finite-horizon undiscounted objective (type docs).
    fn discount(&self) -> f64 {
        1.0
    }

    /// `x₀ = [q0, 0, 0]`, deterministic.
    fn reset<R: Rng + ?Sized>(&self, _rng: &mut R, x: &mut [f64]) {
        self.start(x);
    }

    /// One control period (module docs); terminates at `horizon` or on a divergence.
    fn step<R: Rng + ?Sized>(&self, x: &[f64], u: &[f64], _rng: &mut R, x_next: &mut [f64]) -> Step {
        let n = self.arm.n;
        debug_assert!(x.len() == 2 * n + 1 && u.len() == n && x_next.len() == 2 * n + 1);
        if self.diverged(x) {
            x_next.copy_from_slice(x);
            return Step { reward: 0.0, terminated: true, truncated: false };
        }
        let k = self.step_index(x) + 1;
        let (q, rest) = x_next.split_at_mut(n);
        let (qd, t) = rest.split_at_mut(n);
        q.copy_from_slice(&x[..n]);
        qd.copy_from_slice(&x[n..2 * n]);
        let u2: f64 = u.iter().map(|v| v * v).sum();
        let max_speed = self.params.arm.max_speed;
        let mut ok = u2.is_finite();
        if ok {
            self.arm.step_rk4(q, qd, u);
            ok = q.iter().all(|v| v.is_finite()) && qd.iter().all(|v| v.is_finite() && v.abs() <= max_speed);
        }
        if !ok {
            // a named failure: the last finite state, the time marked
            x_next[..2 * n].copy_from_slice(&x[..2 * n]);
            x_next[2 * n] = DIVERGED_TIME;
            return Step { reward: -DIVERGENCE_PENALTY, terminated: true, truncated: false };
        }
        t[0] = k as f64 * self.params.arm.dt;
        let mut reward = -self.params.control_cost * u2 * self.params.arm.dt;
        let ee = || self.arm.end_effector(q);
        if let Some(v) = self.params.via_point
            && v.step == k
        {
            let e = ee();
            reward -= v.weight * ((e[0] - v.point[0]).powi(2) + (e[1] - v.point[1]).powi(2));
        }
        let terminated = k >= self.params.horizon;
        if terminated {
            let e = ee();
            reward -= (e[0] - self.params.target[0]).powi(2) + (e[1] - self.params.target[1]).powi(2);
        }
        Step { reward, terminated, truncated: false }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use rand::RngExt;
    use rand_pcg::Pcg64;

    fn arm_with(n: usize, gravity: f64, damping: f64, substeps: usize) -> PlanarArm {
        let mut p = ArmParams::uniform(n);
        p.gravity = gravity;
        p.damping = vec![damping; n];
        p.substeps = substeps;
        // unequal masses and lengths, so nothing cancels by symmetry
        for i in 0..n {
            p.masses[i] *= 1.0 + 0.3 * ((i * 7 % 5) as f64 - 2.0) / 2.0;
            p.lengths[i] *= 1.0 + 0.2 * ((i * 3 % 4) as f64 - 1.5) / 1.5;
        }
        PlanarArm::new(p).unwrap()
    }

    fn random_state(n: usize, rng: &mut Pcg64, speed: f64) -> (Vec<f64>, Vec<f64>) {
        let q = (0..n).map(|_| rng.random_range(-3.0..3.0)).collect();
        let qd = (0..n).map(|_| rng.random_range(-speed..speed)).collect();
        (q, qd)
    }

    /// Energy after `seconds` of free motion (no torque, no damping, with gravity).
    fn energy_drift(arm: &PlanarArm, seconds: f64, seed: u128) -> f64 {
        let n = arm.n_links();
        let mut rng = Pcg64::new(seed, 5);
        let (mut q, mut qd) = random_state(n, &mut rng, 2.0);
        let tau = vec![0.0; n];
        let e0 = arm.energy(&q, &qd);
        let steps = (seconds / arm.params.dt).round() as usize;
        let mut worst: f64 = 0.0;
        for _ in 0..steps {
            arm.step_rk4(&mut q, &mut qd, &tau);
            worst = worst.max((arm.energy(&q, &qd) - e0).abs());
        }
        // relative to the energy's scale: kinetic + |potential| range
        worst / (e0.abs() + 1.0)
    }

    /// Without damping and torque `E` is conserved up to the integrator's error, which for
    /// RK4 is `O(h⁴)` per unit time. Random starts (angles in ±3 rad, speeds up to 2 rad/s),
    /// unequal masses and lengths, gravity 9.81, 10 s of motion: the worst relative drift
    /// `max_t |E(t) − E(0)| / (|E(0)| + 1 J)` at `h = 0.25 ms` (dt 0.01, 40 substeps) was
    /// 6e-14, 2.6e-10 and 5.6e-7 for N = 1, 2, 7 (the 7-link chain whips its light distal
    /// links); the bound is 2e-6. Halving `h` from 0.5 ms cuts the drift by about 16 (the
    /// order of the method; asserted > 8 for N = 2, 7, where the drift is above rounding).
    #[test]
    fn energy_is_conserved_without_damping_and_torque() {
        for n in [1, 2, 7] {
            for seed in 0..3 {
                let coarse = energy_drift(&arm_with(n, 9.81, 0.0, 20), 10.0, seed);
                let fine = energy_drift(&arm_with(n, 9.81, 0.0, 40), 10.0, seed);
                println!(
                    "N = {n}, seed {seed}: relative drift over 10 s {coarse:e} (h = 0.5 ms), {fine:e} (0.25 ms)"
                );
                assert!(fine < 2e-6, "N = {n}: relative drift {fine:e}");
                if n > 1 {
                    assert!(
                        coarse / fine > 8.0,
                        "N = {n}: drift ratio {} is not fourth order",
                        coarse / fine
                    );
                }
            }
        }
    }

    /// The injected fault: a Coriolis term with the wrong sign breaks energy conservation by
    /// orders of magnitude more than the bound (for N = 1 there is no Coriolis term).
    #[test]
    fn a_wrong_coriolis_sign_fails_the_energy_test() {
        for n in [2, 7] {
            let faulty = arm_with(n, 9.81, 0.0, 40).with_wrong_coriolis_sign();
            let drift = energy_drift(&faulty, 10.0, 0);
            assert!(drift > 1e-3, "N = {n}: the faulty arm drifted only {drift:e}");
        }
    }

    /// With damping and no torque, `dE/dt = −q̇ᵀDq̇`: a central difference of `E` along the
    /// RK4 trajectory (step `h`, error `O(h²)`) matches it to 1e-6 relative, and `E` decreases.
    #[test]
    fn damping_dissipates_energy_at_the_rate_qd_d_qd() {
        for n in [1, 2, 7] {
            let mut p = arm_with(n, 9.81, 0.0, 1).params.clone();
            p.damping = (0..n).map(|i| 0.01 + 0.005 * i as f64).collect();
            p.dt = 1e-5;
            let arm = PlanarArm::new(p.clone()).unwrap();
            let mut rng = Pcg64::new(9, n as u128);
            let (mut q, mut qd) = random_state(n, &mut rng, 2.0);
            let tau = vec![0.0; n];
            let mut e_prev = arm.energy(&q, &qd);
            for _ in 0..200 {
                let (q0, qd0) = (q.clone(), qd.clone());
                let rate: f64 = -(0..n).map(|i| p.damping[i] * qd0[i] * qd0[i]).sum::<f64>();
                // E at t ± dt
                let (mut qa, mut qda) = (q0.clone(), qd0.clone());
                arm.step_rk4(&mut qa, &mut qda, &tau);
                let mut back = p.clone();
                back.dt = -p.dt;
                // integrate backwards by negating time: step the arm with dt < 0 (bypassing
                // validation, which refuses it for users)
                let arm_back = PlanarArm { params: back, ..arm.clone() };
                let (mut qb, mut qdb) = (q0.clone(), qd0.clone());
                arm_back.step_rk4(&mut qb, &mut qdb, &tau);
                let fd = (arm.energy(&qa, &qda) - arm.energy(&qb, &qdb)) / (2.0 * p.dt);
                assert!((fd - rate).abs() <= 1e-6 * (rate.abs() + 1e-3), "N = {n}: dE/dt {fd} vs {rate}");
                let e = arm.energy(&qa, &qda);
                assert!(e < e_prev, "energy rose");
                e_prev = e;
                (q, qd) = (qa, qda);
            }
        }
    }

    /// One link, point mass at length `l`, gravity `g`: the rest is `q = −π/2`, and
    /// `θ = q + π/2` obeys `θ̈ = −(g/l) sin θ`. For `θ0 = 0.01` the closed form
    /// `θ0 cos(ωt)`, `ω = √(g/l)`, is off by the nonlinearity: the frequency shift
    /// `−ωθ0²/16` (a phase error `θ0³ωt/16`) and the third harmonic `θ0³/192`, so the bound
    /// is twice that plus the RK4 error.
    #[test]
    fn one_link_pendulum_matches_the_small_angle_solution() {
        let (l, g) = (0.7, 9.81);
        let mut p = ArmParams::uniform(1);
        p.lengths = vec![l];
        p.masses = vec![2.0];
        p.damping = vec![0.0];
        p.gravity = g;
        p.substeps = 10;
        let arm = PlanarArm::new(p).unwrap();
        let th0 = 0.01;
        let omega = (g / l).sqrt();
        let (mut q, mut qd) = ([th0 - std::f64::consts::FRAC_PI_2], [0.0]);
        let mut worst: f64 = 0.0;
        for k in 1..=300 {
            arm.step_rk4(&mut q, &mut qd, &[0.0]);
            let t = k as f64 * 0.01;
            let theta = q[0] + std::f64::consts::FRAC_PI_2;
            let bound = 2.0 * th0.powi(3) * (omega * t / 16.0 + 1.0 / 192.0) + 1e-9;
            let err = (theta - th0 * (omega * t).cos()).abs();
            assert!(
                err <= bound,
                "t = {t}: θ = {theta} vs {} (error {err:e} > {bound:e})",
                th0 * (omega * t).cos()
            );
            worst = worst.max(err / th0);
        }
        // and the check has power: a wrong length (ω off by 1%) is far outside the bound
        let omega_wrong = omega * 1.01;
        let (mut q, mut qd) = ([th0 - std::f64::consts::FRAC_PI_2], [0.0]);
        let mut caught = false;
        for k in 1..=300 {
            arm.step_rk4(&mut q, &mut qd, &[0.0]);
            let t = k as f64 * 0.01;
            let bound = 2.0 * th0.powi(3) * (omega * t / 16.0 + 1.0 / 192.0) + 1e-9;
            caught |= (q[0] + std::f64::consts::FRAC_PI_2 - th0 * (omega_wrong * t).cos()).abs() > bound;
        }
        assert!(caught && worst < 1e-4, "worst relative error {worst:e}");
    }

    /// The inverse dynamics by Newton–Euler, a route independent of the Lagrangian: the
    /// accelerations of the point masses from the kinematics, then the moment balance of the
    /// sub-chain beyond each joint about that joint,
    /// `τ_i − d_i q̇_i = Σ_{k≥i} (p_k − p_{i−1}) × m_k (a_k + g ŷ)`.
    fn newton_euler(arm: &PlanarArm, q: &[f64], qd: &[f64], qdd: &[f64]) -> Vec<f64> {
        let n = arm.n_links();
        let mut pos = vec![[0.0; 2]; n + 1];
        arm.joint_positions(q, &mut pos);
        let (mut phi, mut w, mut al) = (0.0, 0.0, 0.0);
        let mut acc = vec![[0.0; 2]; n + 1];
        let mut a = [0.0, 0.0];
        for j in 0..n {
            phi += q[j];
            w += qd[j];
            al += qdd[j];
            let (s, c) = phi.sin_cos();
            let l = arm.l[j];
            a[0] += l * (-al * s - w * w * c);
            a[1] += l * (al * c - w * w * s);
            acc[j + 1] = a;
        }
        let g = arm.params.gravity;
        (0..n)
            .map(|i| {
                let mut moment = 0.0;
                for k in i + 1..=n {
                    let r = [pos[k][0] - pos[i][0], pos[k][1] - pos[i][1]];
                    let f = [arm.m[k - 1] * acc[k][0], arm.m[k - 1] * (acc[k][1] + g)];
                    moment += r[0] * f[1] - r[1] * f[0];
                }
                moment + arm.d[i] * qd[i]
            })
            .collect()
    }

    proptest! {
        /// `M(q)` is symmetric positive definite, and `½q̇ᵀMq̇` equals the kinetic energy of
        /// the point masses with velocities from central differences of their positions.
        #[test]
        fn mass_matrix_is_spd_and_gives_the_kinetic_energy(
            n in 1usize..=10,
            seed in 0u64..1_000_000,
        ) {
            let arm = arm_with(n, 0.0, 0.0, 1);
            let mut rng = Pcg64::new(seed as u128, 17);
            let (q, qd) = random_state(n, &mut rng, 3.0);
            let mut m = vec![0.0; n * n];
            arm.mass_matrix(&q, &mut m);
            let scale = m.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            for i in 0..n {
                for j in 0..n {
                    prop_assert!((m[i * n + j] - m[j * n + i]).abs() <= 1e-14 * scale);
                }
            }
            // positive definite: the kernel's Cholesky test, and a finite SPD solve
            let mm = nac_linalg::Matrix::from_row_major(n, n, m.clone()).unwrap();
            prop_assert!(nac_linalg::is_positive_definite(&mm), "M(q) is not positive definite");
            let x = nac_linalg::solve_spd(&mm, &vec![1.0; n]);
            prop_assert!(x.as_ref().is_ok_and(|x| x.iter().all(|v| v.is_finite())), "{:?}", x);
            let ke: f64 = (0..n).map(|i| (0..n).map(|j| qd[i] * m[i * n + j] * qd[j]).sum::<f64>()).sum::<f64>() * 0.5;
            let h = 1e-6;
            let (mut pp, mut pm) = (vec![[0.0; 2]; n + 1], vec![[0.0; 2]; n + 1]);
            let qp: Vec<f64> = q.iter().zip(&qd).map(|(a, b)| a + h * b).collect();
            let qm: Vec<f64> = q.iter().zip(&qd).map(|(a, b)| a - h * b).collect();
            arm.joint_positions(&qp, &mut pp);
            arm.joint_positions(&qm, &mut pm);
            let ke_fd: f64 = (1..=n).map(|k| {
                let vx = (pp[k][0] - pm[k][0]) / (2.0 * h);
                let vy = (pp[k][1] - pm[k][1]) / (2.0 * h);
                0.5 * arm.m[k - 1] * (vx * vx + vy * vy)
            }).sum();
            prop_assert!((ke - ke_fd).abs() <= 1e-7 * (1.0 + ke), "{} vs {}", ke, ke_fd);
            prop_assert!((arm.energy(&q, &qd) - ke).abs() <= 1e-12 * (1.0 + ke));
        }

        /// Forward dynamics inverted by Newton–Euler gives back the torque.
        #[test]
        fn forward_dynamics_agrees_with_newton_euler(
            n in 1usize..=10,
            seed in 0u64..1_000_000,
            gravity in prop_oneof![Just(0.0), Just(9.81)],
        ) {
            let arm = arm_with(n, gravity, 0.02, 1);
            let mut rng = Pcg64::new(seed as u128, 23);
            let (q, qd) = random_state(n, &mut rng, 3.0);
            let tau: Vec<f64> = (0..n).map(|_| rng.random_range(-0.5..0.5)).collect();
            let mut qdd = vec![0.0; n];
            arm.forward_dynamics(&q, &qd, &tau, &mut qdd);
            let back = newton_euler(&arm, &q, &qd, &qdd);
            let scale = 1.0 + tau.iter().chain(&back).fold(0.0f64, |a, v| a.max(v.abs()));
            for i in 0..n {
                prop_assert!((back[i] - tau[i]).abs() <= 1e-9 * scale, "joint {}: {} vs {}", i, back[i], tau[i]);
            }
        }
    }

    /// The Newton–Euler check has power: the faulty Coriolis sign is caught at a moving state.
    #[test]
    fn newton_euler_catches_the_wrong_coriolis_sign() {
        let arm = arm_with(3, 9.81, 0.0, 1).with_wrong_coriolis_sign();
        let (q, qd, tau) = ([0.3, -0.6, 1.1], [1.5, -2.0, 0.7], [0.1, 0.0, -0.2]);
        let mut qdd = [0.0; 3];
        arm.forward_dynamics(&q, &qd, &tau, &mut qdd);
        let back = newton_euler(&arm, &q, &qd, &qdd);
        assert!(back.iter().zip(&tau).any(|(a, b)| (a - b).abs() > 1e-3), "{back:?}");
    }

    #[test]
    fn end_effector_and_joint_positions() {
        let arm = PlanarArm::new(ArmParams::uniform(3)).unwrap();
        let q = [std::f64::consts::FRAC_PI_2, -std::f64::consts::FRAC_PI_2, 0.0];
        let ee = arm.end_effector(&q);
        assert!((ee[0] - 2.0 / 3.0).abs() < 1e-15 && (ee[1] - 1.0 / 3.0).abs() < 1e-15, "{ee:?}");
        let mut pos = [[0.0; 2]; 4];
        arm.joint_positions(&q, &mut pos);
        assert_eq!(pos[3], ee);
        assert!((pos[1][1] - 1.0 / 3.0).abs() < 1e-15 && pos[1][0].abs() < 1e-15);
        assert!((arm.reach() - 1.0).abs() < 1e-15);
    }

    /// Closed-loop stability of the tracking controller nac-motor uses, at the default arm
    /// parameters, N = 1…10: `τ = M(q0)(ω²(y_d − q) + 2ω(ẏ_d − q̇))`, `ω = 20 rad/s`, held over
    /// each 10 ms control period, with the zero-weight DMP reference
    /// `y_d = q0 + Δ(1 − (1 + at)e^{−at})`, `a = 12.5/s`, to random offsets `Δ_j ∈ [−0.5, 0.5]`
    /// rad on every joint (20 draws per N): no divergence, and the arm settles on the goal.
    /// Joint-wise gains (`diag M(q0)` instead of `M(q0)`) diverge from N = 2 on: the check has
    /// power.
    #[test]
    fn tracking_is_stable_at_the_default_step_for_every_n() {
        let track = |n: usize, full: bool, rng: &mut Pcg64| -> Option<f64> {
            let task = ReachingTask::new(ReachParams::reaching(n)).unwrap();
            let arm = task.arm();
            let q0 = task.params().q0.clone();
            let mut m = vec![0.0; n * n];
            arm.mass_matrix(&q0, &mut m);
            let omega = 20.0;
            let off: Vec<f64> = (0..n).map(|_| rng.random_range(-0.5..0.5)).collect();
            let (mut q, mut qd, mut tau) = (q0.clone(), vec![0.0; n], vec![0.0; n]);
            for k in 0..200 {
                let t = k as f64 * 0.01;
                let e = (-12.5 * t).exp();
                let (r, rd) = (1.0 - (1.0 + 12.5 * t) * e, 12.5 * 12.5 * t * e);
                for i in 0..n {
                    tau[i] = (0..n)
                        .filter(|&j| full || j == i)
                        .map(|j| {
                            m[i * n + j]
                                * (omega * omega * (q0[j] + off[j] * r - q[j])
                                    + 2.0 * omega * (off[j] * rd - qd[j]))
                        })
                        .sum();
                }
                arm.step_rk4(&mut q, &mut qd, &tau);
                if !qd.iter().all(|v| v.is_finite() && v.abs() < arm.params.max_speed) {
                    return None;
                }
            }
            Some((0..n).map(|j| (q[j] - q0[j] - off[j]).abs()).fold(0.0, f64::max))
        };
        let mut rng = Pcg64::new(15, 1);
        for n in 1..=MAX_LINKS {
            for _ in 0..20 {
                let err = track(n, true, &mut rng);
                assert!(err.is_some_and(|e| e < 1e-2), "N = {n}: {err:?}");
            }
        }
        for n in [2, 5, 10] {
            assert!((0..20).any(|_| track(n, false, &mut rng).is_none()), "joint-wise gains held at N = {n}");
        }
    }

    #[test]
    fn reaching_rewards_and_termination() {
        let mut p = ReachParams::via_point(2);
        p.horizon = 60;
        p.via_point = Some(ViaPoint { point: [0.5, 0.5], step: 20, weight: 2.0 });
        let task = ReachingTask::new(p.clone()).unwrap();
        assert_eq!((task.state_dim(), task.action_dim(), task.discount()), (5, 2, 1.0));
        let mut rng = Pcg64::new(1, 2);
        let (mut x, mut xn) = (vec![0.0; 5], vec![0.0; 5]);
        task.reset(&mut rng, &mut x);
        assert_eq!(x, vec![std::f64::consts::FRAC_PI_4, 0.0, 0.0, 0.0, 0.0]);
        // the same torques applied to a bare arm, rewards computed here
        let arm = PlanarArm::new(p.arm.clone()).unwrap();
        let (mut q, mut qd) = (p.q0.clone(), vec![0.0; 2]);
        for k in 1..=60 {
            let u = [0.05 * (k as f64 * 0.1).sin(), -0.03];
            let st = task.step(&x, &u, &mut rng, &mut xn);
            arm.step_rk4(&mut q, &mut qd, &u);
            let mut want = -1e-3 * (u[0] * u[0] + u[1] * u[1]) * 0.01;
            let ee = arm.end_effector(&q);
            if k == 20 {
                want -= 2.0 * ((ee[0] - 0.5).powi(2) + (ee[1] - 0.5).powi(2));
            }
            if k == 60 {
                want -= (ee[0] - 0.0).powi(2) + (ee[1] - 0.8).powi(2);
            }
            assert!((st.reward - want).abs() <= 1e-15, "step {k}: {} vs {want}", st.reward);
            assert_eq!(st.terminated, k == 60);
            assert!(!st.truncated);
            assert_eq!(&xn[..2], &q[..]);
            assert_eq!(xn[4], k as f64 * 0.01);
            assert_eq!(task.step_index(&xn), k);
            std::mem::swap(&mut x, &mut xn);
        }
    }

    #[test]
    fn divergence_is_a_named_finite_failure() {
        let task = ReachingTask::new(ReachParams::reaching(3)).unwrap();
        let mut rng = Pcg64::new(3, 3);
        let (mut x, mut xn) = (vec![0.0; 7], vec![0.0; 7]);
        task.reset(&mut rng, &mut x);
        for u in [[1e6, 0.0, 0.0], [f64::NAN, 0.0, 0.0], [f64::INFINITY, 1.0, 1.0], [1e200, 1e200, 0.0]] {
            let st = task.step(&x, &u, &mut rng, &mut xn);
            assert!(st.terminated && st.reward == -DIVERGENCE_PENALTY, "{u:?}: {st:?}");
            assert!(task.diverged(&xn) && xn.iter().all(|v| v.is_finite()));
            // a diverged state stays terminal
            let mut x2 = vec![0.0; 7];
            let st2 = task.step(&xn, &[0.0; 3], &mut rng, &mut x2);
            assert!(st2.terminated && st2.reward == 0.0 && task.diverged(&x2));
        }
        let st = task.step(&x, &[0.01, 0.0, 0.0], &mut rng, &mut xn);
        assert!(!st.terminated && !task.diverged(&xn));
    }

    #[test]
    fn bad_parameters_are_named_errors() {
        use EnvError::*;
        let name = |p: ReachParams| match ReachingTask::new(p) {
            Err(InvalidParameter { name, .. }) => name.to_string(),
            Err(NonFinite { what }) => format!("nonfinite {what}"),
            Err(DimensionMismatch { what, .. }) => format!("dim {what}"),
            other => panic!("expected an error, got {other:?}"),
        };
        let base = || ReachParams::reaching(3);
        let mut p = base();
        p.arm.masses[2] = -1.0;
        assert_eq!(name(p), "masses[2]");
        let mut p = base();
        p.arm.masses[0] = 0.0;
        assert_eq!(name(p), "masses[0]");
        let mut p = base();
        p.arm.lengths[1] = 0.0;
        assert_eq!(name(p), "lengths[1]");
        let mut p = base();
        p.arm.lengths[1] = -0.2;
        assert_eq!(name(p), "lengths[1]");
        let mut p = base();
        p.arm.damping[2] = -0.1;
        assert_eq!(name(p), "damping[2]");
        let mut p = base();
        p.arm.damping[2] = f64::NAN;
        assert_eq!(name(p), "nonfinite damping[2]");
        let mut p = base();
        p.arm.masses[1] = f64::INFINITY;
        assert_eq!(name(p), "nonfinite masses[1]");
        let mut p = base();
        p.arm.gravity = -9.81;
        assert_eq!(name(p), "gravity");
        for dt in [0.0, -0.01] {
            let mut p = base();
            p.arm.dt = dt;
            assert_eq!(name(p), "dt");
        }
        let mut p = base();
        p.arm.dt = f64::NAN;
        assert_eq!(name(p), "nonfinite dt");
        let mut p = base();
        p.arm.substeps = 0;
        assert_eq!(name(p), "substeps");
        let mut p = base();
        p.arm.max_speed = 0.0;
        assert_eq!(name(p), "max_speed");
        let mut p = base();
        p.horizon = 0;
        assert_eq!(name(p), "horizon");
        let mut p = base();
        p.target = [0.8, 0.8];
        assert_eq!(name(p), "target");
        let mut p = base();
        p.target = [f64::NAN, 0.0];
        assert_eq!(name(p), "nonfinite target");
        let mut p = base();
        p.control_cost = -1.0;
        assert_eq!(name(p), "control_cost");
        let mut p = base();
        p.q0 = vec![0.0; 2];
        assert_eq!(name(p), "dim q0");
        let mut p = base();
        p.q0[1] = f64::NAN;
        assert_eq!(name(p), "nonfinite q0[1]");
        let mut p = base();
        p.arm.lengths.pop();
        assert_eq!(name(p), "dim lengths");
        for n in [0, 11] {
            // the user passed a link count, so the error names it (not `masses`)
            assert_eq!(name(ReachParams::reaching(n)), "n_links");
        }
        for (step, weight, what) in
            [(0, 1.0, "via_point.step"), (101, 1.0, "via_point.step"), (5, -1.0, "via_point.weight")]
        {
            let mut p = ReachParams::via_point(3);
            p.via_point = Some(ViaPoint { point: [0.3, 0.3], step, weight });
            assert_eq!(name(p), what);
        }
        let mut p = ReachParams::via_point(3);
        p.via_point = Some(ViaPoint { point: [2.0, 0.0], step: 5, weight: 1.0 });
        assert_eq!(name(p), "via_point.point");
        // every default is valid
        for n in 1..=MAX_LINKS {
            ReachingTask::new(ReachParams::reaching(n)).unwrap();
            ReachingTask::new(ReachParams::via_point(n)).unwrap();
        }
    }
}
