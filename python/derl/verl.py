"""A derl formula as verl's custom reward function.

verl (0.9) loads a function by name from a Python file, set in its config as
``reward.custom_reward_function.path`` and ``.name`` (default
``compute_score``), and its reward loop calls it once per response, many
responses at once from a thread pool. Write that file as::

    # my_reward.py
    import derl.verl
    compute_score = derl.verl.compute_score(
        "0.8 * g1 + 0.2 * g2",
        primitives={"g1": correct, "g2": well_formatted},
        domain="paper_math",
        clip=True,
    )

verl calls it by keyword: ``data_source``, ``solution_str``, ``ground_truth``,
``extra_info``, plus ``reward_router_address`` and ``reward_model_tokenizer``
when a reward model is on, plus every ``reward.custom_reward_function.
reward_kwargs`` entry. Each primitive callable is called as
``f(solution_str, **row)`` with the keywords it declares from those; a
``reward_kwargs`` entry that no callable declares is refused rather than
dropped. The answer is verl's dict form, ``{"score": reward}`` plus the value
of every primitive, which verl logs beside the score.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from derl._batch import BatchScorer, Formula, Primitive, Scored, Signal, load
from derl._derl import Reward
from derl.errors import InputError

__all__ = ["ComputeScore", "compute_score"]

_ROW = ("data_source", "ground_truth", "extra_info")
"""The per-sample keywords of verl's reward loop, besides ``solution_str``."""

_REWARD_MODEL = ("reward_router_address", "reward_model_tokenizer")
"""What the reward loop adds when a reward model is on: passed to the
callables that declare them, never refused."""

_BATCHED = ("data_sources", "solution_strs", "ground_truths", "extra_infos")
"""The keywords of verl's former batch reward manager (gone in verl 0.9)."""


class ComputeScore:
    """verl's ``compute_score``: one response in, ``{"score": ..., PRIMITIVE:
    ...}`` out. It keeps no state between calls, so verl's concurrent calls
    are safe. Picklable (verl may ship it to Ray workers) when the primitive
    callables are."""

    reward: Reward
    """The compiled formula."""

    def __init__(self, scorer: BatchScorer) -> None:
        clash = [n for n in scorer.reward.primitives if n == "score"]
        if clash:
            raise InputError(
                "primitive `score` would overwrite the reward in verl's result "
                '{"score": reward, PRIMITIVE: value}; rename it in the domain',
                column="score",
            )
        self._scorer = scorer
        self.reward = scorer.reward
        self.__name__ = "compute_score"

    def __call__(
        self,
        data_source: Any = None,
        solution_str: str | None = None,
        ground_truth: Any = None,
        extra_info: Any = None,
        **kwargs: Any,
    ) -> dict[str, float]:
        self._refuse_unknown(kwargs)
        if solution_str is None:
            raise InputError(
                "compute_score needs solution_str (verl's reward loop passes the decoded "
                "response by that keyword)",
                column="solution_str",
            )
        if not isinstance(solution_str, str):
            raise InputError(
                "solution_str: expected the text of one response (str), found "
                f"{type(solution_str).__name__}; verl 0.9 scores one response per call "
                "(use .batch(...) to score lists)",
                column="solution_str",
            )
        row = {
            "data_source": data_source,
            "ground_truth": ground_truth,
            "extra_info": extra_info,
            **kwargs,
        }
        return _results(self._scorer.score([solution_str], [row]))[0]

    def batch(
        self,
        solution_strs: Sequence[str],
        data_sources: Sequence[Any] | None = None,
        ground_truths: Sequence[Any] | None = None,
        extra_infos: Sequence[Any] | None = None,
        **kwargs: Any,
    ) -> list[dict[str, float]]:
        """Scores many responses in one call (for a custom reward manager or
        offline evaluation): one dict per response, as the per-sample call
        returns. Each argument holds one entry per response; ``kwargs`` are
        the same for every response, as ``reward_kwargs`` are."""
        n = _entries("solution_strs", solution_strs, None)
        for i, s in enumerate(solution_strs):
            if not isinstance(s, str):
                raise InputError(
                    f"solution_strs, row {i}: expected a response's text (str), found "
                    f"{type(s).__name__}",
                    column="solution_strs",
                    row=i,
                )
        columns = {}
        for key, given in zip(_ROW, (data_sources, ground_truths, extra_infos), strict=True):
            if given is not None:
                _entries(key + "s", given, n)
            columns[key] = [None] * n if given is None else list(given)
        self._refuse_unknown(kwargs)
        rows = [{**{k: v[i] for k, v in columns.items()}, **kwargs} for i in range(n)]
        return _results(self._scorer.score(list(solution_strs), rows))

    def _refuse_unknown(self, kwargs: Mapping[str, Any]) -> None:
        """A keyword that no callable declares would be silently dropped (a
        misspelt ``reward_kwargs`` entry, an old batch-manager keyword)."""
        for key in kwargs:
            if key in _REWARD_MODEL or self._scorer.accepts(key):
                continue
            if key in _BATCHED:
                raise InputError(
                    f"compute_score got `{key}`: verl 0.9 has no batch reward manager and "
                    "calls compute_score once per response (solution_str=...); "
                    "use .batch(solution_strs, ...) to score lists",
                    column=key,
                )
            raise InputError(
                f"compute_score got keyword `{key}` (from reward.custom_reward_function."
                "reward_kwargs?), but no primitive or signal callable declares it: add a "
                f"parameter `{key}` to the callables that need it, or remove it from the config",
                column=key,
            )


def _entries(name: str, value: Any, n: int | None) -> int:
    """The length of a per-response argument, refusing a string (which would
    be read one character per response) and a length other than ``n``."""
    if isinstance(value, str | bytes | Mapping) or not (
        isinstance(value, Sequence) or isinstance(value, np.ndarray)
    ):
        raise InputError(
            f"{name}: expected a list with one entry per response, found {type(value).__name__}",
            column=name,
        )
    if n is not None and len(value) != n:
        raise InputError(
            f"{name} has {len(value)} entries; solution_strs has {n} (one per response)",
            column=name,
        )
    return len(value)


def _results(scored: Scored) -> list[dict[str, float]]:
    """verl's dict form of each score: the reward as ``score``, and each
    primitive's value, which verl logs as extra reward info."""
    results = [{"score": float(s)} for s in scored.scores]
    for name, column in scored.primitives.items():
        for result, value in zip(results, column.tolist(), strict=True):
            result[name] = value
    return results


def compute_score(
    formula: Formula,
    primitives: Mapping[str, Primitive],
    *,
    signals: Mapping[str, Signal] | None = None,
    domain: str | None = None,
    stdlib: Any = None,
    clip: bool = False,
) -> ComputeScore:
    """A verl ``compute_score`` computing ``formula`` from per-response
    callables; the arguments are those of :func:`derl.trl.reward_function`."""
    reward = load(formula, domain=domain, stdlib=stdlib, name=None)
    return ComputeScore(BatchScorer(reward, primitives, signals, clip))
