"""Bad input from Python is a named exception, never a panic, NaN or a wrong answer."""

import gymnasium as gym
import numpy as np
import pytest

import nac

A, B, Q, R = [[1.0]], [[1.0]], [[0.5]], [[0.05]]


def lqr():
    return nac.Lqr(A, B, Q, R, 0.95, S0=[[0.09]])


def test_every_error_is_a_value_error_subclass():
    for exc in [nac.UnstablePolicyError, nac.NotStabilizableError, nac.SingularError, nac.ConfigError, nac.LearnerError]:
        assert issubclass(exc, nac.NacError) and issubclass(exc, ValueError)


@pytest.mark.parametrize("kwargs,exc,pattern", [
    (dict(A=[[1.0, 0.0]]), nac.NacError, "A"),  # not square
    (dict(B=[[1.0], [2.0]]), nac.NacError, "B"),  # rows differ from A
    (dict(Q=[[np.nan]]), nac.NacError, r"Q: entry \(0, 0\) is NaN"),
    (dict(R=[[-1.0]]), nac.NacError, "R"),
    (dict(A=[1.0]), ValueError, "A: expected a 2-D array"),
    (dict(A=[[1 + 1j]]), TypeError, "A: expected real numbers"),
    (dict(A=[["x"]]), TypeError, "A: expected real numbers"),
    (dict(A=[[1.0], [2.0, 3.0]]), ValueError, "A"),  # ragged
    (dict(gamma=1.5), nac.NacError, "gamma"),
    (dict(gamma="0.9"), TypeError, "gamma"),
])
def test_bad_lqr_definitions(kwargs, exc, pattern):
    args = dict(A=A, B=B, Q=Q, R=R, gamma=0.95)
    args.update(kwargs)
    with pytest.raises(exc, match=pattern):
        nac.Lqr(**args)


def test_bad_policy_arguments():
    sys = lqr()
    with pytest.raises(nac.NacError, match=r"K: has shape \(1, 2\), expected"):
        sys.evaluate([[0.1, 0.2]], [0.2])
    with pytest.raises(nac.NacError, match="sigma: has 2 entries"):
        sys.evaluate([[-0.5]], [0.2, 0.3])
    with pytest.raises(nac.NacError, match="sigma: entry 0 is 0"):
        sys.evaluate([[-0.5]], [0.0])
    with pytest.raises(nac.NacError, match="(?i)sigma: entry 0 is inf"):
        sys.evaluate([[-0.5]], [np.inf])
    with pytest.raises(nac.UnstablePolicyError):
        sys.evaluate([[0.5]], [0.2])  # 1 + k = 1.5: unstable
    with pytest.raises(TypeError, match="sigma"):
        sys.evaluate([[-0.5]], None)


def test_not_stabilizable_is_named():
    # x' = 2x + 0·u cannot be stabilized
    sys = nac.Lqr([[2.0]], [[0.0]], [[1.0]], [[1.0]], 0.99)
    with pytest.raises(nac.NotStabilizableError):
        sys.optimal()


def test_non_contiguous_and_integer_arrays_give_the_same_answer_as_contiguous_floats():
    a = np.array([[1.0, 0.0], [0.1, 0.9]]).T  # a transposed view: Fortran order
    assert not a.flags["C_CONTIGUOUS"]
    big = np.zeros((4, 4))
    big[::2, ::2] = np.eye(2)  # a strided view
    q_view = big[::2, ::2]
    s1 = nac.Lqr(a, [[0.0], [0.5]], q_view, [[0.1]], 0.95, S0=np.eye(2))
    s2 = nac.Lqr(np.ascontiguousarray(a), [[0.0], [0.5]], np.eye(2), [[0.1]], 0.95, S0=np.eye(2, dtype=np.int64))
    k = np.array([[-0.6, -1.1]])
    assert s1.evaluate(k, [0.3]).J == s2.evaluate(k[:, ::1], [0.3]).J
    np.testing.assert_array_equal(s1.optimal().K, s2.optimal().K)


def test_bad_mdp_definitions():
    P = np.zeros((2, 1, 2))
    P[:, 0, 0] = 1.0
    with pytest.raises(nac.NacError, match="transitions: has shape"):
        nac.Mdp(np.zeros((2, 1, 3)), [[0.0], [0.0]], [1.0, 0.0], 0.9)
    bad = P.copy()
    bad[0, 0, 0] = 0.5
    with pytest.raises(nac.NacError, match="(?i)row"):
        nac.Mdp(bad, [[0.0], [0.0]], [1.0, 0.0], 0.9)
    with pytest.raises(nac.NacError, match="rewards: has shape"):
        nac.Mdp(P, [[0.0, 1.0]], [1.0, 0.0], 0.9)
    with pytest.raises(nac.NacError, match="branching"):
        nac.Mdp.garnet(5, 2, 9, 0.9)
    mdp = nac.Mdp.two_state()
    with pytest.raises(nac.NacError, match=r"policy: has shape"):
        mdp.evaluate(np.ones((3, 2)) / 2)
    with pytest.raises(nac.NacError, match="solve"):
        mdp.gibbs_natural_gradient(np.zeros((2, 2)), solve="fast")
    with pytest.raises(nac.NacError, match="reference action"):
        mdp.gibbs_natural_gradient(np.zeros((2, 2)), solve=5)


def test_bad_environment_arguments_and_actions():
    with pytest.raises(nac.NacError, match="dt"):
        gym.make("nac/CartPolePeters2003-v0", dt=-1.0)
    with pytest.raises(nac.NacError, match="noise_sd"):
        gym.make("nac/CartPolePeters2003-v0", noise_sd=np.nan)
    env = gym.make("nac/CartPolePeters2003-v0").unwrapped
    with pytest.raises(nac.NacError, match="reset"):
        env._native.step(np.zeros(1))  # stepping before any reset
    env.reset(seed=0)
    with pytest.raises(nac.NacError, match="action: has 2 entries"):
        env.step([1.0, 2.0])
    with pytest.raises(nac.NacError, match="(?i)action: entry 0 is nan"):
        env.step([np.nan])
    with pytest.raises(TypeError, match="action"):
        env.step(["left"])
    with pytest.raises(nac.NacError, match="seed"):
        env.reset(seed=-3)
    tab = gym.make("nac/TwoState-v0").unwrapped
    tab.reset(seed=0)
    with pytest.raises(nac.NacError, match="is not an action"):
        tab._native.step(np.array([2.0]))
    with pytest.raises(TypeError, match="action"):
        tab.step(0.5)
