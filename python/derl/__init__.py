"""DERL's reward language from Python.

Compile a reward formula once, then score batches of trajectories from numpy
arrays with the same Cranelift JIT that ``derlc eval`` and ``derl run`` use::

    import numpy as np
    import derl

    reward = derl.compile("0.4 * g1 + 0.6 * g2", domain="paper_math")
    reward.range                      # the proven range, (lo, hi)
    g = np.full(3, 0.5)
    reward.score({"g1": g, "g2": g})  # numpy float64 array, one reward per row

Adapters for RL trainers: :mod:`derl.trl` (TRL's ``GRPOTrainer``) and
:mod:`derl.verl` (verl's ``reward.custom_reward_function``). See ``docs/python.md``.
"""

from derl._derl import Diagnostic, Report, Reward, __version__, check, compile
from derl.errors import CompileError, DerlError, FileError, InputError, UsageError

__all__ = [
    "CompileError",
    "DerlError",
    "Diagnostic",
    "FileError",
    "InputError",
    "Report",
    "Reward",
    "UsageError",
    "__version__",
    "check",
    "compile",
]
