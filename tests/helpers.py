"""Shared test helpers: vehicles built in Python from the reading notes' numbers.

Built here, independently of the card reader, so the physics tests do not depend on it.
"""

from pathlib import Path

import jax.numpy as jnp

from ridejax.curves import PiecewiseLinear, from_card
from ridejax.vehicle import Damper, Vehicle, Wheel

REPO = Path(__file__).resolve().parents[1]
TERRAINS = REPO / "terrains"

# Appendix I test jeep (READING-NOTES table), model units.
JEEP_WS, JEEP_WU, JEEP_J = 2710.0, 410.0, 719.0
JEEP_X = (44.0 / 12.0, -40.0 / 12.0)
JEEP_K, JEEP_KT, JEEP_CT = 143.0 * 12, 675.0 * 12, 0.75 * 12


def jeep(*, linear_damper: float | None = None, tire_damping: float = JEEP_CT, diameter_in=32.0):
    """The Appendix I jeep; ``linear_damper`` (lb-s/ft) replaces the damper by a line."""
    spring = PiecewiseLinear([0.0, 10.0 / 12.0], [0.0, 1430.0], JEEP_K, 4200.0 * 12)
    if linear_damper is None:
        damper = Damper(
            PiecewiseLinear([-34.8 / 12, 0.0, 14.4 / 12], [-480.0, 0.0, 200.0], 0.0, 0.0), True
        )
    else:
        damper = Damper(PiecewiseLinear([0.0], [0.0], linear_damper), True)
    tire_k = from_card([JEEP_KT], [0.0], [100.0])
    tire_c = from_card([tire_damping], [0.0], [100.0])

    def wheel(x):
        return Wheel(jnp.asarray(x), jnp.asarray(JEEP_WU / 4), spring, damper, tire_k, tire_c)

    return Vehicle(
        name="M151A1 1/4 TON TRUCK",
        sprung_weight=jnp.asarray(JEEP_WS),
        pitch_inertia=jnp.asarray(JEEP_J),
        driver_x=jnp.asarray(1.0 / 12.0),
        driver_y=jnp.asarray(0.0),
        wheels=tuple(wheel(x) for x in JEEP_X),
        tire_diameter=jnp.asarray(diameter_in / 12.0),
    )


def journal_chunks(path) -> list[int]:
    """The chunk indices a sweep's journal holds (``[]`` when there is none yet), read
    here from its documented format (``ridejax/journal.py``): lines of ``<sha256 of the
    JSON, 16 hex> <JSON>``, the header first, up to the first line that is cut short or
    whose checksum fails."""
    import hashlib
    import json

    path = Path(path)
    if not path.exists():
        return []
    lines = path.read_bytes().split(b"\n")
    head = json.loads(lines[0].split(b" ", 1)[1])
    assert head["kind"] == "header", head
    out = []
    for line in lines[1:-1]:  # the last element: after the last newline
        digest, _, text = line.partition(b" ")
        if hashlib.sha256(text).hexdigest()[:16].encode() != digest:
            break
        rec = json.loads(text)
        if rec["kind"] == "chunk":
            out.append(rec["chunk"])
    return out
