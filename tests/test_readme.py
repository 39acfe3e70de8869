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


def _readme() -> str:
    return " ".join((REPO / "README.md").read_text().split())  # one line: prose wraps


def test_random_profile_power_claim_is_recomputed():
    """README: "the jeep absorbs A-B W over 3.88-in profiles at 15 mph (seeds 1-4 ...)",
    against the report's Figure 2 (5.02 W on APG31): recomputed here, to the digits shown."""
    import ridejax

    m = re.search(r"absorbs ([\d.]+)-([\d.]+) W over 3\.88-in profiles at 15 mph \(seeds "
                  r"1-4", _readme())
    assert m, "the README's random-profile sentence changed: update this test"
    jeep = ridejax.load_vehicle("m151a1")
    power = [ridejax.ride(jeep, ridejax.random_profile(3.88, seed=s), 15.0).absorbed_power_w
             for s in (1, 2, 3, 4)]
    assert (m.group(1), m.group(2)) == (f"{min(power):.2f}", f"{max(power):.2f}"), power


def test_surface_claims_match_the_notebook_outputs():
    """README's 6 W speeds of the random courses are notebook 03's (full mode, committed):
    a re-run of the notebook that moves them shows here."""
    import json

    m = re.search(r"RAND400 reaches 6 W at ([\d.]+) mph and RAND500 at ([\d.]+) mph, the "
                  r"other eight stay below 6 W up to 31 mph \(RAND350 reaches it at ([\d.]+) "
                  r"mph", _readme())
    assert m, "the README's surface sentence changed: update this test"
    nb = json.loads((REPO / "studies" / "03_speed_limit_surfaces.ipynb").read_text())
    text = "".join("".join(o.get("text", "")) for c in nb["cells"]
                   for o in c.get("outputs", []))
    stock = {}
    for course in ("RAND350", "RAND400", "RAND500"):
        row = re.search(rf"^{course}\s+[\d.]+\s+([\d.]+|nan)\s", text, re.M)
        assert row, f"no {course} row in the notebook's limit-speed table"
        stock[course] = row.group(1)
    assert (stock["RAND400"], stock["RAND500"], stock["RAND350"]) == m.groups()
    for course in ("RAND050", "RAND100", "RAND200", "RAND300"):
        row = re.search(rf"^{course}\s+[\d.]+\s+(\S+)\s", text, re.M)
        assert row and row.group(1) == "nan", course  # below 6 W over the whole grid
