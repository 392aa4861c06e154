"""Type stubs of the nac package (the distribution nac-rl)."""

from . import envs as envs, registry as registry, vector as vector
from ._native import (
    ConfigError as ConfigError,
    LearnerError as LearnerError,
    NacError as NacError,
    NonFiniteError as NonFiniteError,
    Policy as Policy,
    PolicyFileError as PolicyFileError,
    UnsupportedSpaceError as UnsupportedSpaceError,
    NotStabilizableError as NotStabilizableError,
    SingularError as SingularError,
    UnstablePolicyError as UnstablePolicyError,
    __version__ as __version__,
)
from .batch import (
    BatchTrainResult as BatchTrainResult,
    EvaluationResult as EvaluationResult,
    IterationInfo as IterationInfo,
    default_hyperparams as default_hyperparams,
    evaluate as evaluate,
    load_policy as load_policy,
)
from .experiment import RunResult as RunResult, Trial as Trial, run as run
from .learn import TrainResult as TrainResult, train as train
from .paper_learners import PaperTrainResult as PaperTrainResult
from .oracles import (
    FisherVectorCheck as FisherVectorCheck,
    GibbsNaturalGradient as GibbsNaturalGradient,
    Lqr as Lqr,
    LqrEvaluation as LqrEvaluation,
    LqrOptimum as LqrOptimum,
    Mdp as Mdp,
    MdpEvaluation as MdpEvaluation,
    MdpOptimum as MdpOptimum,
    gibbs_policy as gibbs_policy,
)

__all__ = [
    "ConfigError", "LearnerError", "NacError", "NonFiniteError", "PolicyFileError", "UnsupportedSpaceError",
    "Policy", "BatchTrainResult", "EvaluationResult", "IterationInfo", "default_hyperparams", "evaluate",
    "load_policy", "NotStabilizableError", "SingularError", "UnstablePolicyError",
    "FisherVectorCheck", "GibbsNaturalGradient", "Lqr", "LqrEvaluation", "LqrOptimum", "Mdp", "MdpEvaluation",
    "MdpOptimum", "gibbs_policy", "TrainResult", "PaperTrainResult", "train", "RunResult", "Trial", "run", "envs",
    "registry", "vector", "__version__",
]
