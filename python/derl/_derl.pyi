"""Type stubs of the native module ``derl._derl`` (re-exported by ``derl``)."""

import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

__version__: str

_Path = str | os.PathLike[str]
_Columns = Mapping[str, NDArray[np.float64]] | NDArray[np.float64]

class Diagnostic:
    """One error or warning: the fields of ``derlc check --format json``
    (1-based positions), the file it is about and the rendered report."""

    @property
    def severity(self) -> str:
        """``"error"`` or ``"warning"``."""
    @property
    def code(self) -> str:
        """The stable kebab-case code (``derlc explain CODE`` explains it)."""
    @property
    def message(self) -> str:
        """One line saying what is wrong."""
    @property
    def line(self) -> int:
        """1-based line of the span's start."""
    @property
    def column(self) -> int:
        """1-based column of the span's start."""
    @property
    def end_line(self) -> int:
        """1-based line of the span's end."""
    @property
    def end_column(self) -> int:
        """1-based column of the span's end."""
    @property
    def help(self) -> str | None:
        """How to fix it, when a fix is known."""
    @property
    def notes(self) -> list[str]:
        """Extra facts, such as a lint's witness values."""
    @property
    def file(self) -> str:
        """The file the positions refer to (the source, or a domain it uses)."""
    @property
    def rendered(self) -> str:
        """The rustc-style report, as ``derlc check`` prints it."""
    def to_dict(self) -> dict[str, Any]:
        """The object ``derlc check --format json`` prints for it."""

class Reward:
    """A compiled, checked reward formula and its native scorer.

    Picklable: the pickle holds the source, the options and the text of every
    domain the formula used (not a ``stdlib`` path), and is rebuilt by
    compiling them again, to the same bounds, in any process."""

    def score(
        self,
        primitives: _Columns | None = None,
        signals: _Columns | None = None,
        lengths: NDArray[np.integer[Any]] | Sequence[int] | None = None,
        *,
        out: NDArray[np.float64] | None = None,
    ) -> NDArray[np.float64]:
        """Scores a batch of trajectories: one float64 per row.

        ``primitives``: a dict from primitive name to a 1-D float64 array with
        one value per row, or one 2-D float64 array of shape ``(rows,
        len(reward.primitives))`` in the domain's column order. ``signals``: the
        same for per-step signals, every column holding each row's steps one
        after the other (``sum(lengths)`` values); ``lengths``: the steps of
        each row. Columns the formula does not read (see :attr:`reads`) may be
        left out of a dict.

        Contiguous float64 columns, and the columns of a Fortran-ordered 2-D
        array, are read in place; other layouts are copied once per column.
        The GIL is released while the JIT scores. ``out``: a contiguous
        float64 array with one slot per row, written and returned instead of a
        new array (saves the allocation in a training loop). Raises
        :class:`derl.InputError` naming the column (and row) of a bad input:
        an unknown or missing name, a wrong dtype or shape, a value that is not
        finite or lies outside its declared range, a row longer than the
        domain's horizon.
        """
    @property
    def range(self) -> tuple[float, float] | None:
        """The proven reward range ``(lo, hi)``, or None when none was proven."""
    @property
    def canonical(self) -> str:
        """The canonical form (the IR as text): equal for formulas that compute
        the same function, so it deduplicates candidates."""
    @property
    def formatted(self) -> str:
        """The source in ``derlc fmt``'s canonical formatting."""
    @property
    def source(self) -> str:
        """The source as given."""
    @property
    def name(self) -> str:
        """The name diagnostics use for the source."""
    @property
    def diagnostics(self) -> list[Diagnostic]:
        """The warnings of the compile."""
    @property
    def primitives(self) -> list[str]:
        """The primitive names, in the column order of a 2-D array."""
    @property
    def signals(self) -> list[str]:
        """The signal names, in the column order of a 2-D array."""
    @property
    def bounds(self) -> dict[str, tuple[float, float]]:
        """The declared ``(lo, hi)`` of every primitive and signal."""
    @property
    def reads(self) -> list[str]:
        """The names the formula reads: the only columns ``score`` requires."""
    @property
    def horizon(self) -> int | None:
        """The most steps a row may have, if the domain says."""

class Report:
    """What :func:`check` found in one file (one line of ``derlc check
    --format json``)."""

    @property
    def file(self) -> str:
        """The path, as given."""
    @property
    def ok(self) -> bool:
        """True when the file has no error."""
    @property
    def range(self) -> tuple[float, float] | None:
        """The proven reward range, when the file has a reward."""
    @property
    def diagnostics(self) -> list[Diagnostic]:
        """Every error and warning, in source order."""
    def to_dict(self) -> dict[str, Any]:
        """The object ``derlc check --format json`` prints for the file."""

def compile(
    source: str,
    *,
    domain: str | None = None,
    stdlib: _Path | Sequence[_Path] | None = None,
    deny: Sequence[str] | None = None,
    allow: Sequence[str] | None = None,
    name: str | None = None,
) -> Reward:
    """Compiles and checks a reward formula.

    ``domain``: the domain of a bare expression (as ``derlc --domain``);
    ``stdlib``: directories searched for ``DOMAIN.drl`` before the embedded
    standard library; ``deny``/``allow``: lint codes made errors or silenced
    (``"warnings"`` denies every lint); ``name``: how diagnostics name the
    source. Raises :class:`derl.CompileError` with the rendered diagnostics
    when the formula has errors, and :class:`derl.UsageError` where ``derlc``
    exits 2: an unknown lint code, a ``stdlib`` entry that is not a directory.
    """

def check(
    path: _Path,
    *,
    domain: str | None = None,
    stdlib: _Path | Sequence[_Path] | None = None,
    deny: Sequence[str] | None = None,
    allow: Sequence[str] | None = None,
) -> Report:
    """Checks a reward or domain file as ``derlc check`` does. Errors in the
    file are in the report; a file that is missing, unreadable or not UTF-8
    raises :class:`derl.FileError` (an ``OSError``; for a file that is not
    UTF-8 with the line and column of the first bad byte), and options
    ``derlc`` refuses raise :class:`derl.UsageError`."""

def _rebuild(
    source: str,
    name: str,
    domain: str | None,
    deny: list[str],
    allow: list[str],
    domains: list[tuple[str, str, str]],
) -> Reward:
    """Unpickles a :class:`Reward` (its ``__reduce__``)."""

def _read_source(path: _Path) -> str:
    """A formula file's text, read as ``derlc`` reads it; raises
    :class:`derl.FileError`."""
