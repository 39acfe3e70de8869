"""The README's Python examples print what the README says they print.

Every fenced ``python`` block of the README that is followed by a paragraph starting
``prints `...` `` is run (in this process, float64 as a user's ``import ridejax`` gives)
and its last printed line must be that text exactly: the numbers are printed to the
digits the README shows, so any change of the model, the course or the defaults that
moves them shows here.  Slow: the gradient example is a reverse pass over a 13.6 s run
(about 40 s idle on 2 cores).
"""

import contextlib
import io
import re

import pytest

from helpers import REPO

_BLOCK = re.compile(r"```python\n((?:(?!```).)*?)```\n\nprints? `([^`]*)`", re.S)
EXAMPLES = _BLOCK.findall((REPO / "README.md").read_text())


def test_the_readme_has_printed_examples():
    assert EXAMPLES, "no ```python block followed by 'prints `...`' in the README"


@pytest.mark.slow
@pytest.mark.parametrize("code, printed", EXAMPLES, ids=[f"example{i + 1}" for i in
                                                          range(len(EXAMPLES))])
def test_readme_example_prints_what_the_readme_says(code, printed):
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, "README.md", "exec"), {"__name__": "readme_example"})
    assert out.getvalue().strip().splitlines()[-1] == printed
