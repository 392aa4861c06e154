"""The batch natural gradient (``nac.train(env_id, total_steps=…)``) on Gymnasium's
Pendulum-v1: train, save the policy, load it back and evaluate it.

    cargo xtask python examples/python/batch_pendulum.py [--steps 200000] [--seed 0] [--out policy.nacpol]

Prints the mean return of the last iterations, where the wall time went (environment against
learner), and the loaded policy's mean return over 10 evaluation episodes (seeds 10⁶ + e,
never used for learning); a loaded policy acts exactly as the saved one.
"""

import argparse
import os
import tempfile

import numpy as np

import nac


def main() -> None:
    ap = argparse.ArgumentParser(description="the batch natural gradient on Pendulum-v1: train, save, load, evaluate")
    ap.add_argument("--steps", type=int, default=200_000, help="environment steps to learn from")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None, help="where to save the policy (default: a temporary file)")
    args = ap.parse_args()

    def report(info: nac.IterationInfo) -> None:
        if info.iteration % 10 == 0:
            print(f"iteration {info.iteration:4d}  step {info.step:7d}  mean return {info.mean_return:9.1f}")

    res = nac.train("Pendulum-v1", total_steps=args.steps, seed=args.seed, callback=report)
    last = [float(r["mean_return"]) for r in res.history[-5:]]
    print(f"{res.termination} after {res.total_steps} steps; mean return of the last iterations "
          f"{np.nanmean(last):.1f}")
    print(f"wall time: environment {res.env_seconds:.1f} s, learner {res.learner_seconds:.1f} s")

    with tempfile.TemporaryDirectory() as tmp:
        path = args.out if args.out is not None else os.path.join(tmp, "pendulum.nacpol")
        res.policy.save(path)
        policy = nac.load_policy(path)
    obs = np.zeros(policy.obs_dim)
    assert np.array_equal(policy.act(obs), res.policy.act(obs)), "the loaded policy acts differently"
    ev = nac.evaluate(policy, "Pendulum-v1", episodes=10, seed=1_000_000)
    print(f"loaded policy: mean return {ev.mean:.1f} over {len(ev.returns)} episodes")


if __name__ == "__main__":
    main()
