"""The core of the trainer adapters: per-completion primitive callables, one
batched score.

:mod:`derl.trl` and :mod:`derl.verl` differ only in how their trainer calls a
reward function; both hand the completions and their per-row data here, which
calls the user's callables once per completion and scores the whole batch with
one :meth:`derl.Reward.score` call.
"""

from __future__ import annotations

import inspect
import os
from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from derl._derl import Reward, _read_source, compile
from derl.errors import InputError

Formula = str | os.PathLike[str] | Reward
"""A formula: source text, a path to a ``.drl`` file, or a compiled :class:`Reward`."""

Primitive = Callable[..., float]
"""Called as ``f(completion, **row)`` with the keywords it accepts; returns a number."""

Signal = Callable[..., Sequence[float] | NDArray[Any]]
"""Called like a primitive; returns one value per step of the completion."""


def load(formula: Formula, *, domain: str | None, stdlib: Any, name: str | None) -> Reward:
    """The compiled formula: a Reward as it is, a path read and compiled, text compiled."""
    if isinstance(formula, Reward):
        return formula
    if isinstance(formula, os.PathLike):
        path = os.fspath(formula)
        # Read as derlc reads it: a file that is not UTF-8 is a derl.FileError
        # with the line and column of its first bad byte.
        return compile(_read_source(path), domain=domain, stdlib=stdlib, name=name or path)
    return compile(formula, domain=domain, stdlib=stdlib, name=name)


class _Caller:
    """Calls ``fn(completion, **row)`` with only the keywords ``fn`` declares
    (all of them if it takes ``**kwargs``), so callables can name just what
    they need. A class rather than a closure, so that it pickles."""

    def __init__(self, fn: Callable[..., Any]) -> None:
        self.fn = fn
        self.names: frozenset[str] | None = frozenset()
        try:
            params = list(inspect.signature(fn).parameters.values())
        except (TypeError, ValueError):  # builtins without a signature: `len`, ...
            return
        if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params):
            self.names = None  # everything
            return
        kinds = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
        self.names = frozenset(p.name for p in params[1:] if p.kind in kinds)

    def __call__(self, completion: str, row: Mapping[str, Any]) -> Any:
        if self.names is None:
            return self.fn(completion, **row)
        return self.fn(completion, **{k: v for k, v in row.items() if k in self.names})


class Scored(NamedTuple):
    """What one batch scored to: a result of its own, so that concurrent
    calls (verl runs ``compute_score`` from a thread pool) never see each
    other's values."""

    scores: NDArray[np.float64]
    """One reward per completion."""
    primitives: dict[str, NDArray[np.float64]]
    """Each primitive's column, as the formula read it (clipped if asked)."""


class BatchScorer:
    """Computes every primitive and signal of a batch of completions with the
    user's callables, then scores the batch in one call. It holds no state
    between calls, so one scorer may be called from many threads at once."""

    reward: Reward
    """The compiled formula."""

    def __init__(
        self,
        reward: Reward,
        primitives: Mapping[str, Primitive],
        signals: Mapping[str, Signal] | None = None,
        clip: bool = False,
    ) -> None:
        self.reward = reward
        self.clip = clip
        signals = signals or {}
        for names, given, kind in (
            (reward.primitives, primitives, "primitive"),
            (reward.signals, signals, "signal"),
        ):
            _check_callables(given, names, kind)
        missing = [n for n in reward.reads if n not in primitives and n not in signals]
        if missing:
            raise InputError(
                f"the formula reads {', '.join(missing)}: pass a callable for each "
                "(primitives={name: f} or signals={name: f})",
                column=missing[0],
            )
        self._primitives = [(n, _Caller(f)) for n, f in primitives.items()]
        self._signals = [(n, _Caller(f)) for n, f in signals.items()]

    def accepts(self, keyword: str) -> bool:
        """True when some callable declares ``keyword`` (or takes ``**kwargs``)."""
        return any(
            c.names is None or keyword in c.names for _, c in self._primitives + self._signals
        )

    def score(self, completions: Sequence[str], rows: Sequence[Mapping[str, Any]]) -> Scored:
        """Calls the callables on every completion and scores the batch."""
        n = len(completions)
        bounds = self.reward.bounds
        prims: dict[str, NDArray[np.float64]] = {}
        for name, call in self._primitives:
            col = np.empty(n)
            for i, (c, row) in enumerate(zip(completions, rows, strict=True)):
                col[i] = _number(call(c, row), name, i)
            prims[name] = self._clipped(col, bounds[name])
        sigs: dict[str, NDArray[np.float64]] = {}
        lengths: NDArray[np.int64] | None = None
        for name, call in self._signals:
            steps = [
                _steps(call(c, row), name, i)
                for i, (c, row) in enumerate(zip(completions, rows, strict=True))
            ]
            these = np.array([len(s) for s in steps], dtype=np.int64)
            if lengths is not None and not np.array_equal(lengths, these):
                i = int(np.flatnonzero(lengths != these)[0])
                raise InputError(
                    f"signal `{name}`, row {i}: {these[i]} steps, but the other signals have "
                    f"{lengths[i]}; every signal needs one value per step",
                    column=name,
                    row=i,
                )
            lengths = these
            flat = np.concatenate(steps) if steps else np.empty(0)
            sigs[name] = self._clipped(flat, bounds[name])
        if not self._primitives and lengths is None:
            lengths = np.zeros(n, dtype=np.int64)
        scores = self.reward.score(prims, sigs if self._signals else None, lengths)
        return Scored(scores, prims)

    def _clipped(self, col: NDArray[np.float64], bound: tuple[float, float]) -> NDArray[np.float64]:
        return np.clip(col, bound[0], bound[1]) if self.clip else col


def _check_callables(given: Any, names: Sequence[str], kind: str) -> None:
    """Refuses, when the adapter is made, what could only fail per batch: a
    name the domain lacks, a value that cannot be called."""
    if not isinstance(given, Mapping):
        raise InputError(
            f"{kind}s: expected a dict from {kind} name to a callable, "
            f"found {type(given).__name__} {_short(given)}"
        )
    for n, f in given.items():
        if n not in names:
            known = ", ".join(names) or "none"
            raise InputError(
                f"`{n}` is not a {kind} of this formula's domain (its {kind}s: {known})",
                column=n,
            )
        if not callable(f):
            returns = "a number" if kind == "primitive" else "one number per step"
            raise InputError(
                f"{kind} `{n}`: expected a callable f(completion, **row) returning {returns}, "
                f"found {type(f).__name__} {_short(f)}",
                column=n,
            )


def _short(value: Any) -> str:
    """``repr(value)``, cut to fit in a message."""
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _number(value: Any, name: str, row: int) -> float:
    """A primitive callable's value as a float. Only numbers (Python's,
    numpy's, a 0-d array or tensor) are: ``float("0.5")`` would parse a
    string, which is far more often a bug than a value."""
    if not isinstance(value, str | bytes | bytearray) and hasattr(type(value), "__float__"):
        try:
            return float(value)
        except (TypeError, ValueError):
            pass
    raise InputError(
        f"primitive `{name}`, row {row}: its callable returned {type(value).__name__} "
        f"{_short(value)}, not a number (return a float)",
        column=name,
        row=row,
    )


def _steps(value: Any, name: str, row: int) -> NDArray[np.float64]:
    """A signal callable's value: a 1-D sequence of numbers, as float64."""
    array = None
    if not isinstance(value, str | bytes | bytearray):
        try:
            array = np.asarray(value)
        except (TypeError, ValueError):  # ragged lists
            array = None
    if array is None or array.dtype.kind not in "biuf" or array.ndim != 1:
        found = f"{type(value).__name__} {_short(value)}"
        if array is not None and array.dtype.kind in "biuf":
            found += f" (shape {list(array.shape)})"
        raise InputError(
            f"signal `{name}`, row {row}: its callable returned {found}; expected one number "
            "per step (a list or 1-D array of floats)",
            column=name,
            row=row,
        )
    return array.astype(np.float64, copy=False)
