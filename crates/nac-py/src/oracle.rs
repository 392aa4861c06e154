//! The exact oracles: [`LqrSystem`] (J, ∇J, Fisher matrix, natural gradient, P, the Riccati
//! optimum with its certificate) and [`MdpSystem`] (V, Q, A, d^π, the optimum, the Gibbs
//! policy's Fisher matrix and natural gradient). Every number comes from `nac-env` /
//! `nac-algo`; this file only converts.

use crate::cartpole::cartpole_linear;
use crate::convert::{check_len, finite, matrix, opt_matrix, shape2, slice_to_py2, to_py1, to_py2, vector};
use crate::errors::{IntoPy, NacError};
use nac_algo::TabularSolve;
use nac_algo::tabular_natural::{self, DEFAULT_RCOND};
use nac_env::{DiscreteMdp, Environment, Lqr, LqrParams};
use nac_linalg::Matrix;
use nac_policy::GibbsTabular;
use numpy::{
    PyArray1, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3, PyUntypedArrayMethods,
};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// A validated LQR `x' = Ax + Bu + w`, reward `−(xᵀQx + uᵀRu)`, discount `γ`, with its
/// exact oracle (the policy `u ~ N(Kx, diag σ²)`).
#[pyclass(module = "nac._native", frozen)]
pub struct LqrSystem {
    pub(crate) lqr: Lqr,
}

impl LqrSystem {
    fn gain(&self, k: &PyReadonlyArray2<'_, f64>) -> PyResult<Matrix> {
        let (r, c) = shape2(k);
        let (n, m) = (self.lqr.n(), self.lqr.m());
        if (r, c) != (m, n) {
            return Err(NacError::new_err(format!(
                "K: has shape ({r}, {c}), expected (m, n) = ({m}, {n}) for u = Kx"
            )));
        }
        matrix("K", k)
    }

    fn sigma(&self, sigma: &PyReadonlyArray1<'_, f64>) -> PyResult<Vec<f64>> {
        let s = vector("sigma", sigma)?;
        check_len("sigma", s.len(), self.lqr.m(), "m, the number of inputs")?;
        if let Some((i, v)) = s.iter().enumerate().find(|(_, v)| **v <= 0.0) {
            return Err(NacError::new_err(format!(
                "sigma: entry {i} is {v}; every entry must be > 0 (the Fisher matrix needs a stochastic policy)"
            )));
        }
        Ok(s)
    }
}

#[pymethods]
impl LqrSystem {
    /// Validates the system (shapes, finiteness, `Q ⪰ 0`, `R ≻ 0`, `γ ∈ [0, 1)`, `W ⪰ 0`).
    #[new]
    #[pyo3(signature = (a, b, q, r, gamma, w = None, mu0 = None, s0 = None))]
    fn new(
        a: PyReadonlyArray2<'_, f64>,
        b: PyReadonlyArray2<'_, f64>,
        q: PyReadonlyArray2<'_, f64>,
        r: PyReadonlyArray2<'_, f64>,
        gamma: f64,
        w: Option<PyReadonlyArray2<'_, f64>>,
        mu0: Option<PyReadonlyArray1<'_, f64>>,
        s0: Option<PyReadonlyArray2<'_, f64>>,
    ) -> PyResult<Self> {
        let mut p =
            LqrParams::new(matrix("A", &a)?, matrix("B", &b)?, matrix("Q", &q)?, matrix("R", &r)?, gamma);
        p.w = opt_matrix("W", w.as_ref())?;
        p.s0 = opt_matrix("S0", s0.as_ref())?;
        p.mu0 = mu0.as_ref().map(|m| vector("mu0", m)).transpose()?;
        Ok(Self { lqr: Lqr::new(p).py_err("LQR")? })
    }

    /// The Peters 2003 cart-pole's LQR (`dt` seconds per step, default 1/60; transition
    /// noise of standard deviation `noise_sd`, default 0).
    #[staticmethod]
    #[pyo3(signature = (dt = None, noise_sd = 0.0))]
    fn cartpole(dt: Option<f64>, noise_sd: f64) -> PyResult<Self> {
        Ok(Self { lqr: cartpole_linear(dt, noise_sd)?.lqr().clone() })
    }

    /// `n`, the state dimension.
    #[getter]
    fn n(&self) -> usize {
        self.lqr.n()
    }

    /// `m`, the input dimension.
    #[getter]
    fn m(&self) -> usize {
        self.lqr.m()
    }

    /// `γ`.
    #[getter]
    fn gamma(&self) -> f64 {
        self.lqr.gamma()
    }

    /// The system's matrices: `A, B, Q, R, W, S0, mu0` (the defaults filled in).
    fn matrices<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("A", to_py2(py, self.lqr.a())?)?;
        d.set_item("B", to_py2(py, self.lqr.b())?)?;
        d.set_item("Q", to_py2(py, self.lqr.q())?)?;
        d.set_item("R", to_py2(py, self.lqr.r())?)?;
        d.set_item("W", to_py2(py, self.lqr.w())?)?;
        d.set_item("S0", to_py2(py, self.lqr.s0())?)?;
        d.set_item("mu0", to_py1(py, self.lqr.mu0()))?;
        Ok(d)
    }

    /// `√γ ρ(A + BK)`: the policy is stable iff it is below 1.
    fn scaled_radius(&self, k: PyReadonlyArray2<'_, f64>) -> PyResult<f64> {
        let k = self.gain(&k)?;
        self.lqr.scaled_radius(&k).py_err("scaled_radius")
    }

    /// `J(K, σ)`, the unnormalized expected return (Eq. 2 before the `1 − γ`).
    fn expected_return(
        &self,
        k: PyReadonlyArray2<'_, f64>,
        sigma: PyReadonlyArray1<'_, f64>,
    ) -> PyResult<f64> {
        let k = self.gain(&k)?;
        let s = vector("sigma", &sigma)?;
        check_len("sigma", s.len(), self.lqr.m(), "m, the number of inputs")?;
        self.lqr.expected_return(&k, &s).py_err("expected_return")
    }

    /// The exact evaluation of `u ~ N(Kx, diag σ²)`: a dict of `J, J_norm, grad_J,
    /// grad_J_norm, fisher, natural_gradient` (θ = [vec(K) row-major, σ]), `P, c,
    /// second_moment, H, q0, scaled_radius`.
    fn evaluate<'py>(
        &self,
        py: Python<'py>,
        k: PyReadonlyArray2<'_, f64>,
        sigma: PyReadonlyArray1<'_, f64>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let k = self.gain(&k)?;
        let s = self.sigma(&sigma)?;
        let ev = self.lqr.evaluate(&k, &s).py_err("evaluate")?;
        let d = PyDict::new(py);
        d.set_item("scaled_radius", ev.scaled_radius())?;
        d.set_item("J", ev.j())?;
        d.set_item("J_norm", ev.j_norm())?;
        d.set_item("grad_J", to_py1(py, ev.grad_j()))?;
        d.set_item("grad_J_norm", to_py1(py, &ev.grad_j_norm()))?;
        d.set_item("fisher", to_py2(py, &ev.fisher().py_err("evaluate: Fisher matrix")?)?)?;
        match ev.natural_gradient() {
            Ok(w) => {
                d.set_item("natural_gradient", to_py1(py, &w))?;
                d.set_item("natural_gradient_error", py.None())?;
            }
            Err(e) => {
                d.set_item("natural_gradient", py.None())?;
                d.set_item("natural_gradient_error", e.to_string())?;
            }
        }
        d.set_item("P", to_py2(py, ev.p())?)?;
        d.set_item("c", ev.c())?;
        d.set_item("second_moment", to_py2(py, ev.second_moment())?)?;
        d.set_item("H", to_py2(py, ev.h())?)?;
        d.set_item("q0", ev.q0())?;
        Ok(d)
    }

    /// The optimal deterministic gain from the discounted Riccati equation, with its
    /// certificate: a dict of `K, P, J, scaled_radius` (`√γ ρ(A + BK*)`), `spectral_radius`
    /// (`ρ(A + BK*)`) and `residual` (the equation's relative backward error at `P*`,
    /// recomputed independently of the solver).
    fn optimal<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let o = self.lqr.optimal().py_err("optimal")?;
        let l = &self.lqr;
        let residual =
            nac_linalg::riccati_residual(l.a(), l.b(), l.q(), l.r(), l.gamma(), &o.p).py_err("optimal")?;
        let closed = l.closed_loop(&o.k).py_err("optimal")?;
        let rho = nac_linalg::spectral_radius(&closed).py_err("optimal")?;
        let d = PyDict::new(py);
        d.set_item("K", to_py2(py, &o.k)?)?;
        d.set_item("P", to_py2(py, &o.p)?)?;
        d.set_item("J", o.j)?;
        d.set_item("scaled_radius", o.scaled_radius)?;
        d.set_item("spectral_radius", rho)?;
        d.set_item("residual", residual)?;
        Ok(d)
    }
}

/// A validated finite MDP with its exact oracle.
#[pyclass(module = "nac._native", frozen)]
pub struct MdpSystem {
    pub(crate) mdp: DiscreteMdp,
}

impl MdpSystem {
    fn table(&self, name: &str, a: &PyReadonlyArray2<'_, f64>) -> PyResult<Vec<f64>> {
        let (r, c) = shape2(a);
        let (n, m) = (self.mdp.n_states(), self.mdp.n_actions());
        if (r, c) != (n, m) {
            return Err(NacError::new_err(format!(
                "{name}: has shape ({r}, {c}), expected (n_states, n_actions) = ({n}, {m})"
            )));
        }
        let v: Vec<f64> = a.as_array().iter().copied().collect();
        finite(name, &v)?;
        Ok(v)
    }
}

fn garnet_mdp(
    n_states: usize,
    n_actions: usize,
    branching: usize,
    gamma: f64,
    seed: u64,
) -> PyResult<DiscreteMdp> {
    let mut rng = rand_pcg::Pcg64::new(u128::from(seed), 0);
    DiscreteMdp::garnet(n_states, n_actions, branching, gamma, &mut rng).py_err("garnet")
}

#[pymethods]
impl MdpSystem {
    /// Validates `transitions[s, a, s']`, `rewards[s, a]`, `start[s]`, `γ ∈ [0, 1)` and the
    /// terminal states.
    #[new]
    #[pyo3(signature = (transitions, rewards, start, gamma, terminal = None))]
    fn new(
        transitions: PyReadonlyArray3<'_, f64>,
        rewards: PyReadonlyArray2<'_, f64>,
        start: PyReadonlyArray1<'_, f64>,
        gamma: f64,
        terminal: Option<Vec<usize>>,
    ) -> PyResult<Self> {
        let sh = transitions.shape().to_vec();
        let (n, m) = (sh[0], sh[1]);
        if sh[2] != n {
            return Err(NacError::new_err(format!(
                "transitions: has shape ({}, {}, {}), expected (n_states, n_actions, n_states)",
                sh[0], sh[1], sh[2]
            )));
        }
        let rs = shape2(&rewards);
        if rs != (n, m) {
            return Err(NacError::new_err(format!(
                "rewards: has shape ({}, {}), expected (n_states, n_actions) = ({n}, {m})",
                rs.0, rs.1
            )));
        }
        let p: Vec<f64> = transitions.as_array().iter().copied().collect();
        finite("transitions", &p)?;
        let r: Vec<f64> = rewards.as_array().iter().copied().collect();
        finite("rewards", &r)?;
        let s0 = vector("start", &start)?;
        let mut mdp = DiscreteMdp::new(n, m, &p, &r, &s0, gamma).py_err("MDP")?;
        if let Some(t) = terminal {
            mdp = mdp.with_terminal_states(&t).py_err("MDP terminal states")?;
        }
        Ok(Self { mdp })
    }

    /// The two-state MDP (`nac_env::DiscreteMdp::two_state`).
    #[staticmethod]
    fn two_state(gamma: f64) -> PyResult<Self> {
        Ok(Self { mdp: DiscreteMdp::two_state(gamma).py_err("two_state")? })
    }

    /// The deterministic chain of `n_states` states.
    #[staticmethod]
    fn chain(n_states: usize, gamma: f64) -> PyResult<Self> {
        Ok(Self { mdp: DiscreteMdp::chain(n_states, gamma).py_err("chain")? })
    }

    /// The 6-state RiverSwim.
    #[staticmethod]
    fn riverswim(gamma: f64) -> PyResult<Self> {
        Ok(Self { mdp: DiscreteMdp::riverswim(gamma).py_err("riverswim")? })
    }

    /// A GARNET drawn from `Pcg64::new(seed, 0)` (the same MDP as a `cargo xtask run`
    /// config's `garnet` with that seed).
    #[staticmethod]
    fn garnet(n_states: usize, n_actions: usize, branching: usize, gamma: f64, seed: u64) -> PyResult<Self> {
        Ok(Self { mdp: garnet_mdp(n_states, n_actions, branching, gamma, seed)? })
    }

    /// `|S|`.
    #[getter]
    fn n_states(&self) -> usize {
        self.mdp.n_states()
    }

    /// `|A|`.
    #[getter]
    fn n_actions(&self) -> usize {
        self.mdp.n_actions()
    }

    /// `γ`.
    #[getter]
    fn gamma(&self) -> f64 {
        self.mdp.discount()
    }

    /// The model: `transitions (S, A, S)`, `rewards (S, A)`, `start (S,)`, `terminal` (list).
    fn arrays<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let (n, m) = (self.mdp.n_states(), self.mdp.n_actions());
        let d = PyDict::new(py);
        d.set_item("transitions", PyArray1::from_slice(py, self.mdp.transitions()).reshape([n, m, n])?)?;
        d.set_item("rewards", slice_to_py2(py, self.mdp.rewards(), n, m)?)?;
        d.set_item("start", to_py1(py, self.mdp.start()))?;
        let terminal: Vec<usize> = (0..n).filter(|&s| self.mdp.is_terminal(s)).collect();
        d.set_item("terminal", terminal)?;
        Ok(d)
    }

    /// The exact evaluation of the policy table `pi[s, a]`: `v, q, advantage,
    /// state_distribution` (normalized discounted `d^π`), `J, J_norm`.
    fn evaluate<'py>(
        &self,
        py: Python<'py>,
        policy: PyReadonlyArray2<'_, f64>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let pi = self.table("policy", &policy)?;
        let ev = self.mdp.evaluate(&pi).py_err("evaluate")?;
        evaluation_dict(py, &ev)
    }

    /// The optimal deterministic policy by policy iteration: `actions, policy, v, q, J,
    /// J_norm, iterations`.
    fn optimal<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let (n, m) = (self.mdp.n_states(), self.mdp.n_actions());
        let o = self.mdp.optimal().py_err("optimal")?;
        let d = PyDict::new(py);
        d.set_item("actions", o.actions.clone())?;
        d.set_item("policy", slice_to_py2(py, &o.policy, n, m)?)?;
        d.set_item("v", to_py1(py, &o.v))?;
        d.set_item("q", slice_to_py2(py, &o.q, n, m)?)?;
        d.set_item("J", o.j)?;
        d.set_item("J_norm", o.j_norm)?;
        d.set_item("iterations", o.iterations)?;
        Ok(d)
    }

    /// The Gibbs policy `π(a|s) ∝ exp θ[s, a]`: its exact `gradient` (∇J_norm, Eq. 4),
    /// all-action Fisher matrix `fisher` (Eq. 6, `S·A × S·A`), natural gradient `w`
    /// (Eq. 7, `S × A`), with the solve's `rank` and `condition` and the policy's
    /// `evaluation`. `solve`: `"min_norm"` (the shortest `w`, rows summing to zero),
    /// `"most_probable"`, or an integer reference action.
    #[pyo3(signature = (theta, solve = None))]
    fn gibbs_natural_gradient<'py>(
        &self,
        py: Python<'py>,
        theta: PyReadonlyArray2<'_, f64>,
        solve: Option<Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let (n, m) = (self.mdp.n_states(), self.mdp.n_actions());
        let th = self.table("theta", &theta)?;
        let solve = match solve {
            None => TabularSolve::MinimumNorm { rcond: DEFAULT_RCOND },
            Some(s) => {
                if let Ok(a) = s.extract::<usize>() {
                    TabularSolve::ReferenceAction(a)
                } else {
                    match s.extract::<String>().ok().as_deref() {
                        Some("min_norm") => TabularSolve::MinimumNorm { rcond: DEFAULT_RCOND },
                        Some("most_probable") => TabularSolve::MostProbableReference,
                        _ => {
                            return Err(NacError::new_err(format!(
                                "solve: {} is not 'min_norm', 'most_probable' or a reference action index",
                                s.repr()?
                            )));
                        }
                    }
                }
            }
        };
        let policy = GibbsTabular::new(n, m, &th).py_err("gibbs_natural_gradient: theta")?;
        let g =
            tabular_natural::natural_gradient(&self.mdp, &policy, solve).py_err("gibbs_natural_gradient")?;
        let d = PyDict::new(py);
        d.set_item("gradient", slice_to_py2(py, &g.gradient, n, m)?)?;
        d.set_item("fisher", to_py2(py, &g.fisher)?)?;
        d.set_item("w", slice_to_py2(py, &g.w, n, m)?)?;
        d.set_item("rank", g.rank)?;
        d.set_item("condition", g.condition)?;
        d.set_item("evaluation", evaluation_dict(py, &g.evaluation)?)?;
        Ok(d)
    }
}

fn evaluation_dict<'py>(py: Python<'py>, ev: &nac_env::DiscreteEvaluation) -> PyResult<Bound<'py, PyDict>> {
    let (n, m) = (ev.n_states, ev.n_actions);
    let d = PyDict::new(py);
    d.set_item("policy", slice_to_py2(py, &ev.policy, n, m)?)?;
    d.set_item("v", to_py1(py, &ev.v))?;
    d.set_item("q", slice_to_py2(py, &ev.q, n, m)?)?;
    d.set_item("advantage", slice_to_py2(py, &ev.advantage, n, m)?)?;
    d.set_item("state_distribution", to_py1(py, &ev.state_distribution))?;
    d.set_item("J", ev.j)?;
    d.set_item("J_norm", ev.j_norm)?;
    Ok(d)
}
