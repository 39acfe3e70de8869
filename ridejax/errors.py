"""The one error family every reader, writer and check raises.

Every error ridejax raises on purpose is a :class:`RidejaxError`:

* :class:`InputError` -- bad input.  It names where the bad datum is (file, card or
  line, columns), which field it is, what value was found and what was expected, so
  the CLI can print it in one or two lines without a traceback (exit status 2).
* :class:`SimulationError` -- good-looking input whose run went wrong (it diverged:
  non-finite or absurd values).  It names the run of a batch, the time and the
  quantity (exit status 3).

:class:`ModelWarning` marks data that can be simulated but is probably not what the
user meant.
"""

from __future__ import annotations

import warnings

__all__ = ["RidejaxError", "InputError", "SimulationError", "ModelWarning", "warn"]


class RidejaxError(Exception):
    """Base of every error ridejax raises on purpose (catch this to catch them all)."""


class InputError(RidejaxError, ValueError):
    """Bad input: a file, a card, a field, a value, and what was expected.

    Attributes:
        file: path of the file (or a description such as ``"<vehicle>"``), or None.
        card: card or line number (1-based), or None.
        columns: ``(first, last)`` column range (1-based, inclusive), or None.
        field: name of the field, e.g. ``"WS"`` or ``"wheel 2 spring"``.
        value: the offending text or value (repr-able), or None.
        expected: what would have been accepted.
    """

    def __init__(
        self,
        expected: str,
        *,
        file: str | None = None,
        card: int | None = None,
        columns: tuple[int, int] | None = None,
        field: str | None = None,
        value: object = None,
    ):
        self.file = None if file is None else str(file)
        self.card = card
        self.columns = columns
        self.field = field
        self.value = value
        self.expected = expected
        super().__init__(self._message())

    def _message(self) -> str:
        where = []
        if self.file is not None:
            where.append(_cut(self.file, MAX_QUOTED))
        if self.card is not None:
            where.append(f"card {self.card}")
        if self.columns is not None:
            where.append(f"columns {self.columns[0]}-{self.columns[1]}")
        head = ", ".join(where)
        what = f"field {self.field}" if self.field else ""
        if self.value is not None:
            text = _cut(repr(self.value), MAX_QUOTED)
            what = f"{what} = {text}" if what else f"value {text}"
        parts = [p for p in (head, what) if p]
        prefix = ": ".join(parts)
        return f"{prefix}: expected {self.expected}" if prefix else f"expected {self.expected}"

    def located(self, *, file: str | None = None, card: int | None = None,
                columns: tuple[int, int] | None = None) -> InputError:
        """A copy of this error with the file (card, columns) filled in where missing."""
        return InputError(
            self.expected,
            file=self.file if self.file is not None else file,
            card=self.card if self.card is not None else card,
            columns=self.columns if self.columns is not None else columns,
            field=self.field,
            value=self.value,
        )


MAX_QUOTED = 120
"""Longest file name or value an error message quotes whole (characters); a longer one
(a 100 kB line, a 300-character path) is cut in the middle, saying how long it was."""


def _cut(text: str, limit: int) -> str:
    if len(text) <= limit:
        return text
    keep = (limit - 30) // 2
    return f"{text[:keep]}...[{len(text)} characters]...{text[-keep:]}"


class SimulationError(RidejaxError, RuntimeError):
    """A run that went wrong although its input passed validation (it diverged).

    Attributes:
        message: the whole message (also ``str(error)``).
        run: index of the run in its batch, or None for a single run.
        time_s: simulated time of the first bad sample, s, or None.
        quantity: what went bad (e.g. ``"wheel 1 vertical acceleration"``), or None.
        value: its value there, or None.
    """

    def __init__(self, message: str, *, run: int | None = None, time_s: float | None = None,
                 quantity: str | None = None, value: object = None):
        self.message = message
        self.run = run
        self.time_s = time_s
        self.quantity = quantity
        self.value = value
        super().__init__(message)


class ModelWarning(UserWarning):
    """Data that can be simulated but is probably not what the user meant."""


def warn(message: str) -> None:
    warnings.warn(message, ModelWarning, stacklevel=3)
