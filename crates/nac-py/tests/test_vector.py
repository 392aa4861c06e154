"""The native vector environment against single environments (a different code path)."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import nac
from nac.vector import NacVectorEnv


def test_copy_i_is_the_single_environment_seeded_seed_plus_i_with_next_step_autoreset():
    n, seed = 6, 40
    venv = NacVectorEnv("nac/CartPolePeters2003-v0", n)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    singles = [gym.make("nac/CartPolePeters2003-v0").unwrapped for _ in range(n)]
    obs, _ = venv.reset(seed=seed)
    single_obs = [s.reset(seed=seed + i)[0] for i, s in enumerate(singles)]
    np.testing.assert_array_equal(obs, np.array(single_obs))
    rng = np.random.default_rng(0)
    done = np.zeros(n, dtype=bool)
    resets = 0
    for _ in range(400):
        actions = rng.normal(0, 8.0, size=(n, 1))
        obs, rew, term, trunc, _ = venv.step(actions)
        for i, s in enumerate(singles):
            if done[i]:  # NEXT_STEP: this step resets copy i and ignores its action
                x, _ = s.reset()
                r, te, tr = 0.0, False, False
                resets += 1
            else:
                x, r, te, tr, _ = s.step(actions[i])
            np.testing.assert_array_equal(obs[i], x)
            assert (rew[i], term[i], trunc[i]) == (r, te, tr)
        done = term | trunc
    assert resets > 0  # the autoreset path was exercised


def test_make_vec_uses_the_native_vector_environment_and_tabular_copies_work():
    envs = gym.make_vec("nac/RiverSwim-v0", num_envs=4, vectorization_mode="vector_entry_point")
    assert isinstance(envs.unwrapped, NacVectorEnv)
    obs, _ = envs.reset(seed=[1, 2, 3, 4])
    assert obs.dtype == np.int64 and obs.shape == (4,)
    obs, rew, term, trunc, _ = envs.step(np.array([1, 1, 0, 1]))
    assert obs.shape == (4,) and rew.shape == (4,)
    with pytest.raises(nac.NacError, match=r"actions\[2\]"):
        envs.step(np.array([1, 1, 7, 1]))


def test_vector_environment_rejects_bad_actions_by_name():
    venv = NacVectorEnv("nac/CartPolePeters2003-v0", 3)
    venv.reset(seed=0)
    with pytest.raises(nac.NacError, match="actions: has shape"):
        venv.step(np.zeros((2, 1)))
    with pytest.raises(nac.NacError, match=r"(?i)actions\[1\]: entry 0 is nan"):
        venv.step(np.array([[0.0], [np.nan], [0.0]]))
    with pytest.raises(TypeError, match="actions"):
        venv.step(np.array([["a"], ["b"], ["c"]]))
    with pytest.raises(nac.NacError, match="num_envs"):
        NacVectorEnv("nac/CartPolePeters2003-v0", 0)


def test_the_gil_is_released_while_rust_steps_the_copies():
    import threading
    import time

    n = 2_000_000  # one vector step takes a good fraction of a second
    venv = NacVectorEnv("nac/CartPolePeters2003-v0", n)
    venv.reset(seed=0)
    actions = np.zeros((n, 1))
    span = {}

    def work():
        span["start"] = time.perf_counter()
        for _ in range(3):
            venv.step(actions)
        span["end"] = time.perf_counter()

    t = threading.Thread(target=work)
    ticks = []
    t.start()
    while t.is_alive():
        ticks.append(time.perf_counter())
        time.sleep(0.001)
    t.join()
    inside = [x for x in ticks if span["start"] < x < span["end"]]
    # the Python work of a step (array conversion) holds the GIL; the Rust loop must not
    assert len(inside) > 20, (span["end"] - span["start"], len(inside))
