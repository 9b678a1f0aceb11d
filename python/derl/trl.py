"""A derl formula as a reward function of TRL's ``GRPOTrainer``.

::

    from trl import GRPOTrainer
    import derl.trl

    reward = derl.trl.reward_function(
        "0.8 * g1 + 0.2 * g2",
        primitives={"g1": correct, "g2": well_formatted},   # f(completion, **row) -> float
        domain="paper_math",
        clip=True,
    )
    trainer = GRPOTrainer(model=..., reward_funcs=[reward], ...)

TRL calls the function with the batch's completions and the dataset's other
columns; each primitive callable is called once per completion as
``f(completion, **row)`` with the keywords it declares from ``prompt``,
``completion_ids`` and that row's dataset columns (say ``answer``), and the
batch is scored in one call. TRL logs the rewards as ``rewards/NAME/mean``;
the mean of each primitive is logged as ``NAME/PRIMITIVE``.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from derl._batch import BatchScorer, Formula, Primitive, Signal, load
from derl._derl import Reward

__all__ = ["DroppedColumnWarning", "RewardFunction", "reward_function"]

_BATCH_WIDE = frozenset({"trainer_state", "log_extra", "log_metric"})
"""The keywords GRPOTrainer passes about the whole batch rather than per row."""


class DroppedColumnWarning(UserWarning):
    """A keyword the reward function was called with could not be passed to
    the callables row by row (it is not one entry per completion)."""


def _text(completion: Any) -> str:
    """A completion's text: the string, or the last message's content for
    conversational datasets (a list of ``{"role", "content"}`` messages)."""
    if isinstance(completion, str):
        return completion
    if isinstance(completion, Sequence) and completion and isinstance(completion[-1], Mapping):
        return str(completion[-1].get("content", ""))
    return str(completion)


class RewardFunction:
    """A reward function with TRL's signature (``completions, **kwargs ->
    list[float]``) and a ``__name__`` that TRL logs it under. Picklable when
    the primitive callables are."""

    __name__: str
    reward: Reward
    """The compiled formula."""

    def __init__(self, scorer: BatchScorer, name: str, log_primitives: bool) -> None:
        self._scorer = scorer
        self.reward = scorer.reward
        self.__name__ = name
        self.__qualname__ = name
        self._log_primitives = log_primitives
        self._warned: set[str] = set()

    def __call__(
        self,
        completions: Sequence[Any],
        prompts: Sequence[Any] | None = None,
        completion_ids: Sequence[Any] | None = None,
        **kwargs: Any,
    ) -> list[float | None]:
        n = len(completions)
        columns = self._columns(n, kwargs)
        if prompts is not None:
            columns["prompt"] = prompts
        if completion_ids is not None:
            columns["completion_ids"] = completion_ids
        rows = [{k: v[i] for k, v in columns.items()} for i in range(n)]
        scored = self._scorer.score([_text(c) for c in completions], rows)
        log_metric = kwargs.get("log_metric")
        if self._log_primitives and callable(log_metric) and n > 0:
            for name, col in scored.primitives.items():
                log_metric(f"{self.__name__}/{name}", float(col.mean()))
        # TRL's protocol allows None (no reward); a formula always has one.
        values: list[float | None] = scored.scores.tolist()
        return values

    def _columns(self, n: int, kwargs: Mapping[str, Any]) -> dict[str, Any]:
        """The per-row values: what TRL passes with one entry per completion
        (the dataset's columns). Its batch-wide keywords are not columns; any
        other keyword that is not one entry per completion cannot be handed
        to the callables row by row, and a warning says so, once per name."""
        columns: dict[str, Any] = {}
        for k, v in kwargs.items():
            if k in _BATCH_WIDE:
                continue
            if isinstance(v, Sequence | np.ndarray) and not isinstance(v, str | bytes):
                if len(v) == n:
                    columns[k] = v
                    continue
                why = f"it has {len(v)} entries for {n} completions"
            else:
                why = f"it is a {type(v).__name__}, not one entry per completion"
            if k not in self._warned:
                self._warned.add(k)
                warnings.warn(
                    f"{self.__name__}: dataset column `{k}` is dropped ({why}); the "
                    "primitive callables will not receive it",
                    DroppedColumnWarning,
                    stacklevel=3,
                )
        return columns


def reward_function(
    formula: Formula,
    primitives: Mapping[str, Primitive],
    *,
    signals: Mapping[str, Signal] | None = None,
    domain: str | None = None,
    stdlib: Any = None,
    name: str | None = None,
    clip: bool = False,
    log_primitives: bool = True,
) -> RewardFunction:
    """A TRL reward function computing ``formula`` from per-completion callables.

    ``formula``: source text, a path (``pathlib.Path``) to a ``.drl`` file, or a
    :class:`derl.Reward`. ``primitives``/``signals``: a callable per name the
    formula reads (signals return one value per step). ``clip``: clamp each
    value into its declared range instead of raising :class:`derl.InputError`
    (``paper_math`` declares ``[1e-6, 1 + 1e-6]``, so 0/1 callables need it).
    ``name``: what TRL logs it as (default ``derl``). Raises
    :class:`derl.CompileError` for a formula with errors and
    :class:`derl.InputError` for a missing or unknown callable.
    """
    reward = load(formula, domain=domain, stdlib=stdlib, name=None)
    scorer = BatchScorer(reward, primitives, signals, clip)
    return RewardFunction(scorer, name or "derl", log_primitives)
