"""Asking an engineer for data, one checked answer at a time (BCRET's and BANALYZE's dialogues).

:class:`Asker` puts a question through an *input function* (like :func:`input`: shows a
prompt, returns the answer, raises :class:`EOFError` at the end) and writes through an
*output function* (one line of text), so a test can script a session and the command
line can run it on a terminal.  An answer that does not parse, or that a check refuses
(:class:`Reject`), is answered with a one-line reason and the question is asked again;
with ``strict`` (answers piped from a file) the first refused answer raises
:class:`AnswerRefused` instead, since asking again would shift every later answer onto
the wrong question.  Input that ends early raises :class:`DialogueEnded`.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Sequence

__all__ = [
    "InputFn",
    "OutputFn",
    "DialogueEnded",
    "AnswerRefused",
    "Reject",
    "Asker",
]


InputFn = Callable[[str], str]
OutputFn = Callable[[str], None]


class DialogueEnded(Exception):
    """The answers ran out (end of input) before the vehicle was complete.

    Attributes:
        question: the question that was being asked.
    """

    def __init__(self, question: str):
        self.question = question
        super().__init__(f"input ended at the question {question!r}")


class AnswerRefused(Exception):
    """An answer refused when answers are not re-asked (``strict``: piped input).

    Attributes:
        question: the question it answered (prompt text).
        answer: the answer as typed.
        reason: why it was refused (one line).
        number: its position in the input, 1-based (the line of an answer file).
    """

    def __init__(self, question: str, answer: str, reason: str, number: int):
        self.question, self.answer, self.reason, self.number = question, answer, reason, number
        super().__init__(f"answer {number} {answer!r} to {question!r} refused: {reason}")


class Reject(ValueError):
    """An answer that cannot be used; the message is the one-line reason."""


# -- reading an answer -----------------------------------------------------------------

_NUM = re.compile(r"[,\s]+")


def _numbers(text: str, count: int, what: str) -> list[float]:
    parts = [p for p in _NUM.split(text.strip()) if p]
    if len(parts) != count:
        got = "nothing" if not parts else f"{len(parts)}"
        raise Reject(f"expected {count} number{'s' if count > 1 else ''} ({what}), got {got}")
    out = []
    for p in parts:
        try:
            v = float(p.replace("D", "E").replace("d", "e"))
        except ValueError:
            raise Reject(f"{p!r} is not a number ({what})") from None
        if not math.isfinite(v):
            raise Reject(f"{p!r} is not a finite number ({what})")
        out.append(v)
    return out


def _integers(text: str, count: int, what: str) -> list[int]:
    vals = _numbers(text, count, what)
    if any(v != int(v) for v in vals):
        raise Reject(f"whole numbers please ({what})")
    return [int(v) for v in vals]


def _yes(text: str) -> bool:
    t = text.strip().lower()
    if t in ("1", "y", "yes"):
        return True
    if t in ("0", "n", "no", "2"):
        return False
    raise Reject("answer 1 (yes) or 0 (no)")


class Asker:
    """Ask until an answer parses and passes its check.

    ``strict``: the first refused answer raises :class:`AnswerRefused` (piped answers:
    asking again would read the next line, meant for the next question).  ``replay``:
    ``(prompt, answer)`` pairs answered again without input (shown as answered), for a
    dialogue re-entered from a later question; ``defaults``: earlier answers offered by
    ``(prompt, occurrence)``, taken on an empty answer.  ``asked`` records every
    accepted ``(prompt, answer)``; ``count`` the answers read.
    """

    def __init__(self, input_fn: InputFn, output_fn: OutputFn, *, strict: bool = False,
                 replay: Sequence[tuple[str, str]] = (),
                 defaults: dict[tuple[str, int], str] | None = None):
        self._input = input_fn
        self.out = output_fn
        self.strict = strict
        self.no_previous_damper = True  # "0 = previous" needs a damper curve before
        self.count = 0
        self.asked: list[tuple[str, str]] = []
        self._replay = list(replay)
        self._defaults = dict(defaults or {})
        self._seen: dict[str, int] = {}

    def input(self, prompt: str) -> str:
        """One answer: replayed, or read (an empty answer takes the offered default)."""
        if self._replay:
            p, text = self._replay.pop(0)
            if p == prompt:
                self.out(prompt + text)
                return text
            self._replay = []  # the dialogue took another path: ask from here on
        occurrence = self._seen.get(prompt, 0)
        default = self._defaults.get((prompt, occurrence))
        shown = prompt if default is None else f"{prompt}[{default}] "
        self.count += 1
        text = self._input(shown)
        if default is not None and not text.strip():
            return default
        return text

    def accepted(self, prompt: str, text: str) -> None:
        self._seen[prompt] = self._seen.get(prompt, 0) + 1
        self.asked.append((prompt, text))

    def refuse(self, prompt: str, text: str, reason: str) -> None:
        """Say why an answer is refused, or raise :class:`AnswerRefused` if ``strict``."""
        if self.strict:
            raise AnswerRefused(prompt.strip(), text, reason, self.count)
        self.out(f"  ** {reason}; please answer again")

    def ask(self, prompt: str, parse: Callable[[str], object], help: str | None = None):
        while True:
            try:
                text = self.input(prompt)
            except EOFError:
                raise DialogueEnded(prompt.strip()) from None
            if text.strip() in ("?", "help") and help:
                self.out(help)
                continue
            try:
                value = parse(text)
            except Reject as r:
                self.refuse(prompt, text, str(r))
                continue
            self.accepted(prompt, text)
            return value

    def numbers(self, prompt, count, what, check=None, help=None, ints=False):
        def parse(text):
            vals = (_integers if ints else _numbers)(text, count, what)
            reason = check(vals) if check else None
            if reason:
                raise Reject(reason)
            return vals
        return self.ask(prompt, parse, help)

    def number(self, prompt, what, check=None, help=None, ints=False):
        return self.numbers(prompt, 1, what, None if check is None else lambda v: check(v[0]),
                            help, ints)[0]

    def yes(self, prompt, help=None) -> bool:
        return self.ask(prompt, _yes, help)
