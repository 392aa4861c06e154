//! The environments, stepped from Python: [`NativeEnv`] (one copy, what the Gymnasium
//! environments wrap) and [`NativeVectorEnv`] (N copies stepped in one call with the GIL
//! released, what `nac.vector` wraps).
//!
//! Seeding is the Rust one: `reset(seed)` starts the generator `Pcg64::new(seed, 0)` and
//! every draw of the environment (start state, transition noise) comes from it, so a Python
//! trajectory equals the Rust rollout `env.reset(&mut rng, x)`, `env.step(x, u, &mut rng,
//! x')`, … with that generator. Copy `i` of a vector environment reset with `seed` is the
//! single environment reset with `seed + i`.

use crate::cartpole::{cartpole_linear, cartpole_nonlinear};
use crate::convert::{check_len, finite, slice_to_py2, to_py1};
use crate::errors::NacError;
use nac_env::{CartPoleLinear, CartPoleNonlinear, DiscreteMdp, Environment, Lqr, Step};
use numpy::{PyArray1, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;
use rand::Rng;
use rand_pcg::Pcg64;

/// One of the workspace's environments.
#[derive(Debug, Clone)]
pub enum AnyEnv {
    /// The Peters 2003 linear cart-pole.
    CartPole(CartPoleLinear),
    /// The nonlinear cart-pole.
    CartPoleNonlinear(CartPoleNonlinear),
    /// A general LQR.
    Lqr(Lqr),
    /// A finite MDP.
    Mdp(DiscreteMdp),
}

impl Environment for AnyEnv {
    fn state_dim(&self) -> usize {
        match self {
            AnyEnv::CartPole(e) => e.state_dim(),
            AnyEnv::CartPoleNonlinear(e) => e.state_dim(),
            AnyEnv::Lqr(e) => e.state_dim(),
            AnyEnv::Mdp(e) => e.state_dim(),
        }
    }
    fn action_dim(&self) -> usize {
        match self {
            AnyEnv::CartPole(e) => e.action_dim(),
            AnyEnv::CartPoleNonlinear(e) => e.action_dim(),
            AnyEnv::Lqr(e) => e.action_dim(),
            AnyEnv::Mdp(e) => e.action_dim(),
        }
    }
    fn discount(&self) -> f64 {
        match self {
            AnyEnv::CartPole(e) => e.discount(),
            AnyEnv::CartPoleNonlinear(e) => e.discount(),
            AnyEnv::Lqr(e) => e.discount(),
            AnyEnv::Mdp(e) => e.discount(),
        }
    }
    fn reset<R: Rng + ?Sized>(&self, rng: &mut R, x: &mut [f64]) {
        match self {
            AnyEnv::CartPole(e) => e.reset(rng, x),
            AnyEnv::CartPoleNonlinear(e) => e.reset(rng, x),
            AnyEnv::Lqr(e) => e.reset(rng, x),
            AnyEnv::Mdp(e) => e.reset(rng, x),
        }
    }
    fn step<R: Rng + ?Sized>(&self, x: &[f64], u: &[f64], rng: &mut R, x_next: &mut [f64]) -> Step {
        match self {
            AnyEnv::CartPole(e) => e.step(x, u, rng, x_next),
            AnyEnv::CartPoleNonlinear(e) => e.step(x, u, rng, x_next),
            AnyEnv::Lqr(e) => e.step(x, u, rng, x_next),
            AnyEnv::Mdp(e) => e.step(x, u, rng, x_next),
        }
    }
    fn discrete_sizes(&self) -> Option<(usize, usize)> {
        match self {
            AnyEnv::Mdp(e) => e.discrete_sizes(),
            _ => None,
        }
    }
}

impl AnyEnv {
    /// Checks one action: finite, and for an MDP a whole number in `0..|A|` (the library's
    /// `step` would panic on anything else).
    fn check_action(&self, u: &[f64], what: impl Fn() -> String) -> PyResult<()> {
        if u.iter().all(|v| v.is_finite()) && self.is_action(u) {
            return Ok(());
        }
        finite(&what(), u)?;
        let n_actions = self.discrete_sizes().map_or(0, |(_, a)| a);
        Err(NacError::new_err(format!(
            "{}: {} is not an action of this MDP (a whole number in 0..{n_actions})",
            what(),
            u[0]
        )))
    }

    /// For an MDP, whether `u[0]` is an action index; always true otherwise.
    fn is_action(&self, u: &[f64]) -> bool {
        match self {
            AnyEnv::Mdp(mdp) => u[0].fract() == 0.0 && u[0] >= 0.0 && u[0] < mdp.n_actions() as f64,
            _ => true,
        }
    }
}

/// One environment with its state and generator.
#[pyclass(module = "nac._native")]
pub struct NativeEnv {
    env: AnyEnv,
    rng: Pcg64,
    x: Vec<f64>,
    x_next: Vec<f64>,
    u: Vec<f64>,
    started: bool,
}

impl NativeEnv {
    fn from_env(env: AnyEnv) -> Self {
        let (n, m) = (env.state_dim(), env.action_dim());
        Self {
            env,
            rng: Pcg64::new(0, 0),
            x: vec![0.0; n],
            x_next: vec![0.0; n],
            u: vec![0.0; m],
            started: false,
        }
    }
}

#[pymethods]
impl NativeEnv {
    /// The Peters 2003 cart-pole (linear or nonlinear).
    #[staticmethod]
    #[pyo3(signature = (nonlinear = false, dt = None, noise_sd = 0.0))]
    fn cartpole(nonlinear: bool, dt: Option<f64>, noise_sd: f64) -> PyResult<Self> {
        Ok(Self::from_env(if nonlinear {
            AnyEnv::CartPoleNonlinear(cartpole_nonlinear(dt, noise_sd)?)
        } else {
            AnyEnv::CartPole(cartpole_linear(dt, noise_sd)?)
        }))
    }

    /// The LQR of an [`LqrSystem`](crate::oracle::LqrSystem) (validated there, once).
    #[staticmethod]
    fn from_lqr(system: PyRef<'_, crate::oracle::LqrSystem>) -> Self {
        Self::from_env(AnyEnv::Lqr(system.lqr.clone()))
    }

    /// A finite MDP (from an [`MdpSystem`](crate::oracle::MdpSystem)).
    #[staticmethod]
    fn mdp(system: PyRef<'_, crate::oracle::MdpSystem>) -> Self {
        Self::from_env(AnyEnv::Mdp(system.mdp.clone()))
    }

    /// The state dimension (1 for an MDP: the state index).
    #[getter]
    fn state_dim(&self) -> usize {
        self.env.state_dim()
    }

    /// The action dimension (1 for an MDP: the action index).
    #[getter]
    fn action_dim(&self) -> usize {
        self.env.action_dim()
    }

    /// `γ`.
    #[getter]
    fn gamma(&self) -> f64 {
        self.env.discount()
    }

    /// Draws a start state. With `seed`, first restarts the generator at `Pcg64::new(seed,
    /// 0)`; without, continues the current one.
    #[pyo3(signature = (seed = None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>) -> Bound<'py, PyArray1<f64>> {
        if let Some(s) = seed {
            self.rng = Pcg64::new(u128::from(s), 0);
        }
        self.env.reset(&mut self.rng, &mut self.x);
        self.started = true;
        to_py1(py, &self.x)
    }

    /// One step with action `u` (length `action_dim`): `(next state, reward, terminated,
    /// truncated)`. Stepping after `terminated` or `truncated` without a reset is allowed
    /// and continues from the state reached, as the Rust environment would.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        u: PyReadonlyArray1<'_, f64>,
    ) -> PyResult<(Bound<'py, PyArray1<f64>>, f64, bool, bool)> {
        if !self.started {
            return Err(NacError::new_err("step: call reset() before the first step"));
        }
        let v = u.as_array();
        check_len("action", v.len(), self.u.len(), "the environment's action dimension")?;
        for (d, s) in self.u.iter_mut().zip(v.iter()) {
            *d = *s;
        }
        self.env.check_action(&self.u, || "action".to_string())?;
        let st = self.env.step(&self.x, &self.u, &mut self.rng, &mut self.x_next);
        std::mem::swap(&mut self.x, &mut self.x_next);
        Ok((to_py1(py, &self.x), st.reward, st.terminated, st.truncated))
    }
}

/// `N` copies of one environment, stepped together.
///
/// Autoreset is "next step" (Gymnasium's `AutoresetMode.NEXT_STEP`): the step after a copy
/// terminated or truncated resets that copy, ignores its action, and returns its new start
/// state with reward 0 and both flags false.
#[pyclass(module = "nac._native")]
pub struct NativeVectorEnv {
    env: AnyEnv,
    num: usize,
    rngs: Vec<Pcg64>,
    x: Vec<f64>,
    x_next: Vec<f64>,
    u: Vec<f64>,
    reward: Vec<f64>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    needs_reset: Vec<bool>,
    started: bool,
}

impl NativeVectorEnv {
    fn step_all(&mut self) {
        let (n, m) = (self.env.state_dim(), self.env.action_dim());
        for i in 0..self.num {
            let x = &mut self.x[i * n..(i + 1) * n];
            let rng = &mut self.rngs[i];
            if self.needs_reset[i] {
                self.env.reset(rng, x);
                self.reward[i] = 0.0;
                self.terminated[i] = false;
                self.truncated[i] = false;
                self.needs_reset[i] = false;
                continue;
            }
            let xn = &mut self.x_next[i * n..(i + 1) * n];
            let st = self.env.step(x, &self.u[i * m..(i + 1) * m], rng, xn);
            x.copy_from_slice(xn);
            self.reward[i] = st.reward;
            self.terminated[i] = st.terminated;
            self.truncated[i] = st.truncated;
            self.needs_reset[i] = st.terminated || st.truncated;
        }
    }
}

#[pymethods]
impl NativeVectorEnv {
    /// `num_envs` copies of the environment of `single` (its state is not shared).
    #[new]
    fn new(single: PyRef<'_, NativeEnv>, num_envs: usize) -> PyResult<Self> {
        if num_envs == 0 {
            return Err(NacError::new_err("num_envs: must be at least 1"));
        }
        let env = single.env.clone();
        let (n, m) = (env.state_dim(), env.action_dim());
        let len = |d: usize| {
            num_envs.checked_mul(d).ok_or_else(|| {
                NacError::new_err(format!("num_envs: {num_envs} copies overflow the buffer size"))
            })
        };
        let (nx, nu) = (len(n)?, len(m)?);
        Ok(Self {
            env,
            num: num_envs,
            rngs: (0..num_envs).map(|i| Pcg64::new(i as u128, 0)).collect(),
            x: vec![0.0; nx],
            x_next: vec![0.0; nx],
            u: vec![0.0; nu],
            reward: vec![0.0; num_envs],
            terminated: vec![false; num_envs],
            truncated: vec![false; num_envs],
            needs_reset: vec![false; num_envs],
            started: false,
        })
    }

    /// The number of copies.
    #[getter]
    fn num_envs(&self) -> usize {
        self.num
    }

    /// Resets every copy; with `seeds` (one per copy), copy `i` restarts its generator at
    /// `Pcg64::new(seeds[i], 0)` (the Python layer passes `seed + i` for an integer seed).
    /// Returns the start states, `num_envs × state_dim`.
    #[pyo3(signature = (seeds = None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seeds: Option<Vec<u64>>,
    ) -> PyResult<Bound<'py, numpy::PyArray2<f64>>> {
        let n = self.env.state_dim();
        if let Some(seeds) = seeds {
            check_len("seeds", seeds.len(), self.num, "one per copy")?;
            for (rng, s) in self.rngs.iter_mut().zip(seeds) {
                *rng = Pcg64::new(u128::from(s), 0);
            }
        }
        for i in 0..self.num {
            self.env.reset(&mut self.rngs[i], &mut self.x[i * n..(i + 1) * n]);
        }
        self.needs_reset.iter_mut().for_each(|r| *r = false);
        self.started = true;
        slice_to_py2(py, &self.x, self.num, n)
    }

    /// Steps every copy with `actions` (`num_envs × action_dim`), the GIL released while
    /// Rust steps. Returns `(states, rewards, terminated, truncated)`.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'_, f64>,
    ) -> PyResult<(
        Bound<'py, numpy::PyArray2<f64>>,
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray1<bool>>,
    )> {
        if !self.started {
            return Err(NacError::new_err("step: call reset() before the first step"));
        }
        let (n, m) = (self.env.state_dim(), self.env.action_dim());
        let sh = actions.shape();
        if sh[0] != self.num || sh[1] != m {
            return Err(NacError::new_err(format!(
                "actions: has shape ({}, {}), expected (num_envs, action_dim) = ({}, {m})",
                sh[0], sh[1], self.num
            )));
        }
        match actions.as_slice() {
            Ok(s) => self.u.copy_from_slice(s),
            Err(_) => {
                for (d, s) in self.u.iter_mut().zip(actions.as_array().iter()) {
                    *d = *s;
                }
            }
        }
        for i in 0..self.num {
            if !self.needs_reset[i] {
                self.env.check_action(&self.u[i * m..(i + 1) * m], || format!("actions[{i}]"))?;
            }
        }
        py.detach(|| self.step_all());
        Ok((
            slice_to_py2(py, &self.x, self.num, n)?,
            to_py1(py, &self.reward),
            PyArray1::from_slice(py, &self.terminated),
            PyArray1::from_slice(py, &self.truncated),
        ))
    }
}
