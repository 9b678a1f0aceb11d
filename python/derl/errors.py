"""The exceptions of the ``derl`` package.

Every failure a caller can cause raises a :class:`DerlError`: a formula with
errors raises :class:`CompileError` (with the rendered diagnostics as its
message), a batch that cannot be scored raises :class:`InputError` naming
the column and, where one is at fault, the row, a file that cannot be read as
a formula raises :class:`FileError`, and an option ``derlc`` would refuse
with exit code 2 (an unknown lint code, a ``stdlib`` that is not a
directory) raises :class:`UsageError`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from derl._derl import Diagnostic

__all__ = ["CompileError", "DerlError", "FileError", "InputError", "UsageError"]


class DerlError(Exception):
    """The base class of every error ``derl`` raises."""


class CompileError(DerlError, ValueError):
    """A formula does not compile.

    ``str(error)`` holds the rustc-style report of every diagnostic;
    :attr:`diagnostics` holds them as objects (errors and warnings).
    """

    diagnostics: list[Diagnostic]

    def __init__(self, message: str, diagnostics: list[Diagnostic]) -> None:
        super().__init__(message)
        self.diagnostics = diagnostics


class InputError(DerlError, ValueError):
    """A batch cannot be scored: an unknown or missing column, a wrong dtype or
    shape, a value that is not finite or lies outside its declared range.

    :attr:`column` names the primitive or signal (or ``"lengths"``) at fault,
    :attr:`row` the row (trajectory index), when the error is about one.
    """

    column: str | None
    row: int | None

    def __init__(self, message: str, column: str | None = None, row: int | None = None) -> None:
        super().__init__(message)
        self.column = column
        self.row = row


class FileError(DerlError, OSError):
    """A file cannot be read as a formula: it is missing, unreadable, or not
    UTF-8 text (``derlc`` exits non-zero on the same files).

    :attr:`path` is the file as given; for a file that is not UTF-8,
    :attr:`line` and :attr:`column` (1-based, counting characters as the
    diagnostics do) locate the first invalid byte, and are ``None`` otherwise.
    """

    path: str | None
    line: int | None
    column: int | None

    def __init__(
        self,
        message: str,
        path: str | None = None,
        line: int | None = None,
        column: int | None = None,
    ) -> None:
        # One argument, so that OSError keeps the message as it is (with more
        # it would read them as errno and strerror).
        super().__init__(message)
        self.path = path
        self.line = line
        self.column = column


class UsageError(DerlError, ValueError):
    """An option that ``derlc`` refuses with exit code 2: an unknown lint code
    in ``deny``/``allow``, a ``stdlib`` entry that is not a directory. The
    message says what was given and what is accepted."""
