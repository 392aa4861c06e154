"""The Gymnasium environments: the checker, the Rust trajectories, the flags, the oracles."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import nac
from conftest import rust_trajectory

LQR_KW = dict(A=[[1.0, 0.1], [0.0, 0.9]], B=[[0.0], [0.5]], Q=np.eye(2), R=[[0.1]], gamma=0.95,
              W=np.diag([1e-4, 4e-4]), S0=np.eye(2) * 0.01)

CASES = [
    ("nac/CartPolePeters2003-v0", {}, {"env": "cartpole"}),
    ("nac/CartPolePeters2003-v0", {"noise_sd": 0.01, "dt": 0.02}, {"env": "cartpole", "noise_sd": 0.01, "dt": 0.02}),
    ("nac/CartPoleNonlinear-v0", {"noise_sd": 0.001}, {"env": "cartpole_nonlinear", "noise_sd": 0.001}),
    ("nac/LQR-v0", LQR_KW, {"env": "lqr", **{k: np.asarray(v).tolist() for k, v in LQR_KW.items() if k != "gamma"}, "gamma": 0.95}),
    ("nac/TwoState-v0", {"gamma": 0.8}, {"env": "two_state", "gamma": 0.8}),
    ("nac/Chain-v0", {"n_states": 4}, {"env": "chain", "n_states": 4}),
    ("nac/RiverSwim-v0", {}, {"env": "riverswim"}),
    ("nac/Garnet-v0", {"n_states": 8, "n_actions": 3, "branching": 2, "seed": 5},
     {"env": "garnet", "n_states": 8, "n_actions": 3, "branching": 2, "mdp_seed": 5}),
]


@pytest.mark.parametrize("env_id", sorted(nac.envs.ENV_IDS))
def test_every_environment_passes_the_gymnasium_checker(env_id):
    env = gym.make(env_id, **(LQR_KW if env_id == "nac/LQR-v0" else {}))
    with warnings.catch_warnings():
        # the continuous spaces are unbounded (the paper's cart-pole takes any acceleration)
        warnings.filterwarnings("ignore", message=".*(infinity|symmetric and normalized).*")
        check_env(env.unwrapped, skip_render_check=True)


def actions_for(env, rng, n):
    if isinstance(env.action_space, gym.spaces.Discrete):
        return [int(a) for a in rng.integers(0, env.action_space.n, size=n)]
    return [rng.normal(0.0, 2.0, size=env.action_space.shape) for _ in range(n)]


@pytest.mark.parametrize("env_id,kwargs,spec", CASES)
def test_a_seeded_trajectory_is_the_rust_one_bit_for_bit(env_id, kwargs, spec):
    env = gym.make(env_id, **kwargs).unwrapped
    rng = np.random.default_rng(11)
    ops, ours = [["reset"]], []
    obs, _ = env.reset(seed=1234)
    ours.append(("reset", obs))
    for a in actions_for(env, rng, 300):
        obs, r, terminated, truncated, _ = env.step(a)
        ops.append(["step", np.atleast_1d(np.asarray(a, dtype=float)).tolist()])
        ours.append(("step", obs, r, terminated, truncated))
        if terminated or truncated:
            obs, _ = env.reset()  # continues the generator, as the Rust loop does
            ops.append(["reset"])
            ours.append(("reset", obs))
    theirs = rust_trajectory({**spec, "seed": 1234, "ops": ops})
    assert len(theirs) == len(ours)
    for mine, rust in zip(ours, theirs):
        np.testing.assert_array_equal(np.atleast_1d(mine[1]).astype(float), np.array(rust["x"]))
        if mine[0] == "step":
            assert mine[2] == rust["reward"]
            assert (mine[3], mine[4]) == (rust["terminated"], rust["truncated"])


def test_the_cartpole_truncates_when_it_leaves_the_region_and_never_terminates():
    env = gym.make("nac/CartPolePeters2003-v0").unwrapped
    env.reset(seed=0)
    flags = []
    for _ in range(500):
        _, _, terminated, truncated, _ = env.step([30.0])  # push hard one way
        flags.append((terminated, truncated))
        if truncated:
            break
    assert flags[-1] == (False, True)
    assert not any(t for t, _ in flags)


def test_terminal_states_terminate():
    P = np.zeros((2, 1, 2))
    P[0, 0, 1] = 1.0
    P[1, 0, 1] = 1.0
    mdp = nac.Mdp(P, [[1.0], [0.0]], [1.0, 0.0], 0.9, terminal=[1])
    env = nac.envs.TabularEnv(mdp)
    env.reset(seed=0)
    assert env.step(0)[1:4] == (1.0, True, False)


def test_each_environment_exposes_its_exact_oracle():
    cp = gym.make("nac/CartPolePeters2003-v0").unwrapped
    assert isinstance(cp.oracle, nac.Lqr)
    assert cp.oracle.optimal().K[0, 2] == pytest.approx(-82.1, abs=0.8)
    assert gym.make("nac/CartPoleNonlinear-v0").unwrapped.oracle is None
    lqr = gym.make("nac/LQR-v0", **LQR_KW).unwrapped
    np.testing.assert_array_equal(lqr.oracle.matrices()["A"], np.asarray(LQR_KW["A"]))
    rs = gym.make("nac/RiverSwim-v0").unwrapped
    assert rs.oracle.optimal().actions == [1] * 6


def test_the_return_of_a_policy_run_in_gymnasium_matches_the_oracle():
    # an independent route: Monte Carlo discounted returns of u = Kx + σε, with ε drawn in
    # Python, against the oracle's J(K, σ)
    env = gym.make("nac/LQR-v0", **LQR_KW).unwrapped
    K, sigma, g = np.array([[-0.6, -1.1]]), 0.3, 0.95
    rng = np.random.default_rng(2)
    returns = []
    for e in range(1500):
        x, _ = env.reset(seed=e)
        total, disc = 0.0, 1.0
        for t in range(300):  # γ^300 ≈ 2e-7
            x, r, *_ = env.step(K @ x + sigma * rng.standard_normal(1))
            total += disc * r
            disc *= g
        returns.append(total)
    returns = np.array(returns)
    j = env.oracle.expected_return(K, [sigma])
    se = returns.std(ddof=1) / np.sqrt(returns.size)
    assert abs(returns.mean() - j) < 4 * se, (returns.mean(), j, se)
