"""Drake-free policy search for the landing reflex: spaces, optimizers, modes, the learning loop.

- `policy`: bounded parameters and the unit-cube normalization; the reflex space (t1, duration,
  theta_r).
- `optimizers`: RLPF, random search, PoWER and CMA-ES behind one ask/tell interface.
- `modes`: extraction of several alternative near-optimal policies.
- `runner`: the checkpointed, parallel learning loop and its output files.
- `problems`: the test problems C1 and B2 with known optima.
"""

from drake_hopleg.learning.modes import Mode, extract_modes
from drake_hopleg.learning.optimizers import (
    CMAES,
    OPTIMIZERS,
    RLPF,
    Optimizer,
    PoWER,
    RandomSearch,
    make_optimizer,
)
from drake_hopleg.learning.policy import (
    Parameter,
    PolicySpace,
    reflex_policy_space,
    to_reflex_tuple,
)
from drake_hopleg.learning.problems import B2, C1, PROBLEMS, ProblemObjective, TestProblem
from drake_hopleg.learning.runner import (
    DaskExecutor,
    LearningResult,
    best_reflex_yaml,
    load_checkpoint,
    make_executor,
    modes_yaml,
    run_learning,
    write_best_reflex_yaml,
    write_modes_yaml,
    write_trials_csv,
)

__all__ = [
    "B2",
    "C1",
    "CMAES",
    "OPTIMIZERS",
    "PROBLEMS",
    "RLPF",
    "DaskExecutor",
    "LearningResult",
    "Mode",
    "Optimizer",
    "Parameter",
    "PoWER",
    "PolicySpace",
    "ProblemObjective",
    "RandomSearch",
    "TestProblem",
    "best_reflex_yaml",
    "extract_modes",
    "load_checkpoint",
    "make_executor",
    "make_optimizer",
    "modes_yaml",
    "reflex_policy_space",
    "run_learning",
    "to_reflex_tuple",
    "write_best_reflex_yaml",
    "write_modes_yaml",
    "write_trials_csv",
]
