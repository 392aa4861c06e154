"""nac — the Natural Actor-Critic (Peters, Vijayakumar & Schaal 2003) from Python.

* exact oracles: :class:`Lqr` (J, ∇J, the Fisher matrix, the natural gradient, P, K*, a
  Fisher-vector-product checker) and :class:`Mdp` (V, Q, A, d^π, the optimum, the Gibbs
  policy's natural gradient);
* Gymnasium environments under ``nac/`` (registered on import) and a native vector
  environment (:class:`nac.vector.NacVectorEnv`);
* the batch natural gradient on any Gymnasium environment with ``Box`` spaces
  (:func:`train`, :func:`evaluate`, :class:`Policy`, :func:`load_policy`), the paper's
  learners through a per-step callback (``train(env, "episodic_nac", …)``; with
  ``policy="linear"|"rff"`` on the batch learner's policies, :class:`PaperTrainResult`), and
  ``cargo xtask run`` configs (:func:`run`).

Errors are :class:`NacError` (a ``ValueError``) and its subclasses; wrong types raise
``TypeError``. The user guide is ``docs/python.md``.
"""

from ._native import (
    ConfigError,
    LearnerError,
    NacError,
    NonFiniteError,
    PolicyFileError,
    UnsupportedSpaceError,
    Policy,
    NotStabilizableError,
    SingularError,
    UnstablePolicyError,
    __version__,
)
from .oracles import (
    FisherVectorCheck,
    GibbsNaturalGradient,
    Lqr,
    LqrEvaluation,
    LqrOptimum,
    Mdp,
    MdpEvaluation,
    MdpOptimum,
    gibbs_policy,
)
from .learn import TrainResult, train
from .paper_learners import PaperTrainResult
from .batch import BatchTrainResult, EvaluationResult, IterationInfo, default_hyperparams, evaluate, load_policy
from .experiment import RunResult, Trial, run
from . import envs, registry, vector

registry.register()

__all__ = [
    "ConfigError", "LearnerError", "NacError", "NonFiniteError", "PolicyFileError", "UnsupportedSpaceError",
    "Policy", "BatchTrainResult", "EvaluationResult", "IterationInfo", "default_hyperparams", "evaluate",
    "load_policy", "NotStabilizableError", "SingularError", "UnstablePolicyError",
    "FisherVectorCheck", "GibbsNaturalGradient", "Lqr", "LqrEvaluation", "LqrOptimum", "Mdp", "MdpEvaluation",
    "MdpOptimum", "gibbs_policy", "TrainResult", "PaperTrainResult", "train", "RunResult", "Trial", "run", "envs",
    "registry", "vector", "__version__",
]
