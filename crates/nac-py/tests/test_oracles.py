"""The oracles from Python against ``cargo xtask analyze`` (bit for bit) and against
independent numpy computations (a different route to the same quantity)."""

import json

import numpy as np
import pytest

import nac
from conftest import ROOT, xtask_analyze

EXAMPLES = ["analyze-scalar.json", "analyze-2d.json"]


@pytest.mark.parametrize("name", EXAMPLES)
def test_lqr_oracle_equals_xtask_analyze_bit_for_bit(name):
    path = ROOT / "docs" / "examples" / name
    spec = json.loads(path.read_text())
    cli = xtask_analyze(path)
    lqr = nac.Lqr(spec["A"], spec["B"], spec["Q"], spec["R"], spec["gamma"], spec.get("W"), spec.get("mu0"), spec.get("S0"))
    ev = lqr.evaluate(spec["K"], spec["sigma"])
    assert cli["stable"] is True
    assert ev.scaled_radius == cli["scaled_radius"]
    for ours, theirs in [
        (ev.J, cli["J"]), (ev.J_norm, cli["J_norm"]), (ev.c, cli["c"]), (ev.q0, cli["q0"]),
    ]:
        assert ours == theirs
    for ours, theirs in [
        (ev.grad_J, cli["grad_J"]), (ev.fisher, cli["fisher"]), (ev.natural_gradient, cli["natural_gradient"]),
        (ev.P, cli["P"]), (ev.second_moment, cli["second_moment"]), (ev.H, cli["H"]),
    ]:
        np.testing.assert_array_equal(ours, np.array(theirs))
    opt = lqr.optimal()
    np.testing.assert_array_equal(opt.K, np.array(cli["optimal"]["K"]))
    np.testing.assert_array_equal(opt.P, np.array(cli["optimal"]["P"]))
    assert opt.J == cli["optimal"]["J"]


def numpy_riccati(A, B, Q, R, gamma, iters=20000):
    """Value iteration on the discounted Riccati equation: a route independent of the
    library's structure-preserving doubling."""
    P = np.array(Q, dtype=float)
    for _ in range(iters):
        G = R + gamma * B.T @ P @ B
        Pn = Q + gamma * A.T @ P @ A - gamma**2 * A.T @ P @ B @ np.linalg.solve(G, B.T @ P @ A)
        if np.max(np.abs(Pn - P)) < 1e-15 * max(1.0, np.max(np.abs(P))):
            P = Pn
            break
        P = Pn
    K = -np.linalg.solve(R + gamma * B.T @ P @ B, gamma * B.T @ P @ A)
    return P, K


def test_riccati_optimum_matches_numpy_value_iteration_and_is_certified():
    lqr = nac.Lqr.cartpole()
    mats = lqr.matrices()
    P, K = numpy_riccati(mats["A"], mats["B"], mats["Q"], mats["R"], lqr.gamma)
    opt = lqr.optimal()
    np.testing.assert_allclose(opt.K, K, rtol=1e-9)
    np.testing.assert_allclose(opt.P, P, rtol=1e-9)
    assert opt.stabilizing and opt.scaled_radius < 1.0
    closed = mats["A"] + mats["B"] @ opt.K
    assert opt.spectral_radius == pytest.approx(np.max(np.abs(np.linalg.eigvals(closed))), rel=1e-12)
    assert opt.residual < 1e-12
    # J* = −(tr(P* S0) + γ tr(P* W)/(1 − γ)), W = 0 here
    assert opt.J == pytest.approx(-np.trace(P @ mats["S0"]), rel=1e-9)


def test_gradient_matches_central_differences_of_the_return():
    path = ROOT / "docs" / "examples" / "analyze-2d.json"
    s = json.loads(path.read_text())
    lqr = nac.Lqr(s["A"], s["B"], s["Q"], s["R"], s["gamma"], s["W"], s["mu0"], s["S0"])
    K, sigma = np.array(s["K"]), np.array(s["sigma"])
    ev = lqr.evaluate(K, sigma)
    theta = np.concatenate([K.reshape(-1), sigma])
    h = 1e-6
    fd = np.empty_like(theta)
    for i in range(theta.size):
        up, dn = theta.copy(), theta.copy()
        up[i] += h
        dn[i] -= h
        j = lambda t: lqr.expected_return(t[: K.size].reshape(K.shape), t[K.size:])
        fd[i] = (j(up) - j(dn)) / (2 * h)
    # central differences: truncation O(h²·J''') and rounding O(ε|J|/h) ≈ 1e-10
    np.testing.assert_allclose(ev.grad_J, fd, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(ev.natural_gradient, np.linalg.solve(ev.fisher, ev.grad_J_norm), rtol=1e-10)


def numpy_evaluation(mdp, pi):
    """V, Q, A, d^π and J by numpy's linear solves (Bellman equations), independently."""
    arr = mdp.arrays()
    P, R, mu, g = arr["transitions"], arr["rewards"], arr["start"], mdp.gamma
    S = P.shape[0]
    P_pi = np.einsum("sa,sat->st", pi, P)
    r_pi = np.sum(pi * R, axis=1)
    V = np.linalg.solve(np.eye(S) - g * P_pi, r_pi)
    Q = R + g * np.einsum("sat,t->sa", P, V)
    d = (1 - g) * np.linalg.solve(np.eye(S) - g * P_pi.T, mu)
    return V, Q, Q - V[:, None], d, mu @ V


@pytest.mark.parametrize("make", [
    lambda: nac.Mdp.two_state(0.9), lambda: nac.Mdp.chain(6, 0.8), lambda: nac.Mdp.riverswim(0.95),
    lambda: nac.Mdp.garnet(12, 3, 3, 0.9, seed=4),
])
def test_mdp_oracle_matches_numpy_bellman_solves(make):
    mdp = make()
    rng = np.random.default_rng(1)
    theta = rng.standard_normal((mdp.n_states, mdp.n_actions))
    pi = nac.gibbs_policy(theta)
    V, Q, A, d, J = numpy_evaluation(mdp, pi)
    ev = mdp.evaluate(pi)
    np.testing.assert_allclose(ev.v, V, rtol=1e-11, atol=1e-12)
    np.testing.assert_allclose(ev.q, Q, rtol=1e-11, atol=1e-12)
    np.testing.assert_allclose(ev.advantage, A, rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(ev.state_distribution, d, rtol=1e-11, atol=1e-13)
    assert ev.J == pytest.approx(J, rel=1e-11)
    # Section 4.1: the Gibbs policy's natural gradient is the advantage (minus its
    # per-state mean for the minimum-norm solution), here against numpy's advantage
    ng = mdp.gibbs_natural_gradient(theta)
    np.testing.assert_allclose(ng.w, A - A.mean(axis=1, keepdims=True), rtol=1e-7, atol=1e-9)
    ref = mdp.gibbs_natural_gradient(theta, solve=0)
    np.testing.assert_allclose(ref.w, A - A[:, [0]], rtol=1e-7, atol=1e-9)


def test_optimal_policy_is_greedy_in_its_own_q_and_beats_random_policies():
    mdp = nac.Mdp.garnet(15, 4, 3, 0.9, seed=9)
    opt = mdp.optimal()
    V, Q, *_ = numpy_evaluation(mdp, opt.policy)
    np.testing.assert_array_equal(np.argmax(Q, axis=1), opt.actions)
    rng = np.random.default_rng(3)
    for _ in range(20):
        pi = nac.gibbs_policy(rng.standard_normal((15, 4)) * 3)
        assert mdp.evaluate(pi).J <= opt.J + 1e-12


def test_fisher_vector_product_checker_accepts_the_truth_and_catches_a_wrong_sigma_block():
    lqr = nac.Lqr.cartpole()
    K = lqr.optimal().K * 0.9
    sigma = [0.5]
    F = lqr.fisher(K, sigma)
    good = lqr.check_fisher_vector_product(lambda v: F @ v, K, sigma)
    assert good.passed and good.max_relative_error < 1e-12
    # a common bug: the σ block as 1/σ² instead of 2/σ² (Eq. 6 for the Gaussian's scale)
    wrong = F.copy()
    wrong[-1, -1] /= 2
    bad = lqr.check_fisher_vector_product(lambda v: wrong @ v, K, sigma)
    assert not bad.passed
    assert np.argmax(bad.relative_errors[: F.shape[0]]) == F.shape[0] - 1  # the σ probe is the worst
    # a Monte Carlo FVP (the empirical Fisher of sampled scores) passes at a tolerance set
    # by its sample size, and fails at a tolerance it cannot meet
    rng = np.random.default_rng(5)
    ev = lqr.evaluate(K, sigma)
    n = 200_000
    D = ev.second_moment * (1 - lqr.gamma)  # the normalized d^π's second moment
    x = rng.multivariate_normal(np.zeros(4), D, size=n)
    eps = rng.standard_normal((n, 1))
    s = sigma[0]
    psi = np.hstack([eps / s * x, (eps**2 - 1) / s])
    mc = lqr.check_fisher_vector_product(lambda v: psi.T @ (psi @ v) / n, K, sigma, rtol=0.05)
    assert mc.passed, mc.max_relative_error
    assert not lqr.check_fisher_vector_product(lambda v: psi.T @ (psi @ v) / n, K, sigma, rtol=1e-6).passed
