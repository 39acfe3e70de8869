"""BCRET's data from a TOML spec file whose keys carry their units.

:func:`read_spec` reads the vehicle that BCRET's dialogue asks for (``sprung_weight_lb =
2710``, ``x_in = 44``; SI keys too) and assembles it (:func:`ridejax.bcret_data.assemble`);
every error names the TOML key.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Callable
from pathlib import Path

from .bcret_data import (
    MAX_SEGMENTS,
    MAX_WHEELS,
    CurveData,
    WheelData,
    assemble,
    check_knot,
    check_name,
    check_tandems,
)
from .errors import InputError
from .units import INCH, KILOGRAM, LB_PER_IN, LB_S_PER_IN, METRE, NEWTON
from .vehicle import Vehicle

__all__ = [
    "parse_spec",
    "read_spec",
]


# -- the TOML spec ----------------------------------------------------------------------

_LENGTH = {"in": INCH, "ft": 1.0, "mm": METRE / 1000.0, "m": METRE}
_FORCE = {"lb": 1.0, "n": NEWTON}
_INERTIA = {"slug_ft2": 1.0, "kg_m2": KILOGRAM * METRE**2}
_RATE = {"lb_per_in": LB_PER_IN, "lb_per_ft": 1.0, "n_per_mm": NEWTON * 1000.0 / METRE,
         "n_per_m": NEWTON / METRE}
_DAMPING = {"lb_s_per_in": LB_S_PER_IN, "lb_s_per_ft": 1.0,
            "n_s_per_mm": NEWTON * 1000.0 / METRE, "n_s_per_m": NEWTON / METRE}
_VELOCITY = {"in_per_s": INCH, "ft_per_s": 1.0, "mm_per_s": METRE / 1000.0, "m_per_s": METRE}


class _Table:
    """A TOML table with its dotted path; remembers which keys were used."""

    def __init__(self, data: dict, path: str, file: str):
        self.data, self.path, self.file = data, path, file
        self.used: set[str] = set()

    def key(self, k: str) -> str:
        return f"{self.path}.{k}" if self.path else k

    def error(self, k: str, expected: str, value=None) -> InputError:
        return InputError(expected, file=self.file, field=self.key(k), value=value)

    def has(self, k: str) -> bool:
        return k in self.data

    def raw(self, k: str):
        self.used.add(k)
        return self.data[k]

    def _unit_key(self, base: str, units: dict[str, float]) -> tuple[str, float] | None:
        found = [(k, units[k[len(base) + 1:]]) for k in self.data
                 if k.startswith(base + "_") and k[len(base) + 1:] in units]
        if len(found) > 1:
            raise self.error(found[1][0], f"one of {', '.join(k for k, _ in found)}, not both")
        return found[0] if found else None

    def quantity(self, base: str, units: dict[str, float], *, default: float | None = None,
                 optional: bool = False,
                 check: Callable[[float], str | None] | None = None) -> float | None:
        """The value of ``base_<unit>`` in model units (unit factor applied).

        Absent: ``default`` if given, None if ``optional``, else an error.
        """
        hit = self._unit_key(base, units)
        names = ", ".join(f"{base}_{u}" for u in units)
        if hit is None:
            if default is not None or optional:
                return default
            raise self.error(base, f"a value with its unit in the key: one of {names}")
        k, factor = hit
        v = self.number(k)
        if check is not None:
            reason = check(v)
            if reason:
                raise self.error(k, reason, v)
        return v * factor

    def number(self, k: str) -> float:
        v = self.raw(k)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise self.error(k, "a finite number", v)
        return float(v)

    def integer(self, k: str) -> int:
        v = self.raw(k)
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.error(k, "a whole number", v)
        return v

    def string(self, k: str) -> str:
        v = self.raw(k)
        if not isinstance(v, str):
            raise self.error(k, "a string", v)
        return v

    def table(self, k: str) -> _Table:
        v = self.raw(k)
        if not isinstance(v, dict):
            raise self.error(k, "a table", v)
        return _Table(v, self.key(k), self.file)

    def tables(self, k: str) -> list[_Table]:
        v = self.raw(k)
        if not isinstance(v, list) or not all(isinstance(t, dict) for t in v):
            raise self.error(k, f"an array of tables ([[{k}]])", v)
        return [_Table(t, f"{self.key(k)}[{i + 1}]", self.file) for i, t in enumerate(v)]

    def finish(self) -> None:
        extra = [k for k in self.data if k not in self.used]
        if extra:
            raise self.error(extra[0], "a known key (misspelt, or a unit this key does not take?)")


def _nonneg(v: float) -> str | None:
    return None if v >= 0 else "a value >= 0"


def _positive(v: float) -> str | None:
    return None if v > 0 else "a value > 0"


def _spec_curve(t: _Table, spring: bool) -> CurveData:
    rate = _RATE if spring else _DAMPING
    xunits = _LENGTH if spring else _VELOCITY
    bp_key = None
    for k in t.data:
        if k.startswith("breakpoints_"):
            suffix = k[len("breakpoints_"):]
            for xu, xf in xunits.items():
                fu = suffix[len(xu) + 1:]
                if suffix.startswith(xu + "_") and fu in _FORCE:
                    bp_key = (k, xf, _FORCE[fu], xu, fu)
    if bp_key is None and any(k.startswith("breakpoints") for k in t.data):
        k = next(k for k in t.data if k.startswith("breakpoints"))
        names = "breakpoints_in_lb" if spring else "breakpoints_in_per_s_lb"
        raise t.error(k, f"breakpoints with their units in the key, e.g. {names}")
    if bp_key is None:
        slope = t.quantity("slope", rate, check=_nonneg)
        f0 = t.quantity("force_at_zero", _FORCE, default=0.0) if spring else 0.0
        if not spring and t.has("force_at_zero_lb"):
            raise t.error("force_at_zero_lb", "no force at zero for a damper (it is 0)")
        t.finish()
        return CurveData(slope, (), 0.0, f0)
    k, xf, ff, xu, fu = bp_key
    pts = t.raw(k)
    if (not isinstance(pts, list) or not pts or not all(
            isinstance(p, list) and len(p) == 2 and all(
                isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c)
                for c in p) for p in pts)):
        raise t.error(k, f"a list of [{xu}, {fu}] pairs, e.g. [[0, 0], [10, 1430]]", pts)
    if len(pts) > MAX_SEGMENTS - 1:
        raise t.error(k, f"at most {MAX_SEGMENTS - 1} breakpoints ({MAX_SEGMENTS} segments)",
                      len(pts))
    for j in range(1, len(pts)):
        reason = check_knot(tuple(pts[j - 1]), tuple(pts[j]), xu, fu)
        if reason:
            raise t.error(k, f"breakpoint {j + 1}: {reason}", pts[j])
    init = t.quantity("initial_slope", rate, check=_nonneg)
    final = t.quantity("final_slope", rate, check=_nonneg)
    t.finish()
    return CurveData(init, tuple((float(x) * xf, float(f) * ff) for x, f in pts), final)


def parse_spec(text: str, *, file: str = "<spec>") -> Vehicle:
    """Build a vehicle from the text of a TOML spec; see :func:`read_spec`."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"valid TOML ({e})", file=file) from None
    top = _Table(data, "", file)
    if not top.has("name"):
        raise top.error("name", "the vehicle identification (name = \"...\")")
    name = top.string("name")
    reason = check_name(name)
    if reason:
        raise top.error("name", reason, name)
    ws = top.quantity("sprung_weight", _FORCE, check=_positive)
    wu = top.quantity("unsprung_weight", _FORCE, check=_positive)
    jj = top.quantity("pitch_inertia", _INERTIA, check=_positive)
    dx = top.quantity("driver_x", _LENGTH)
    dy = top.quantity("driver_y", _LENGTH, default=0.0)
    radius = top.quantity("rolling_radius", _LENGTH, check=_nonneg)
    if not top.has("wheel"):
        raise top.error("wheel", "at least one [[wheel]] table, front to rear")
    wtabs = top.tables("wheel")
    if not 1 <= len(wtabs) <= MAX_WHEELS:
        raise top.error("wheel", f"1 to {MAX_WHEELS} [[wheel]] tables", len(wtabs))
    wheels: list[WheelData] = []
    xs: list[float] = []
    have_damper = False
    for i, wt in enumerate(wtabs):
        x = wt.quantity("x", _LENGTH)
        if xs and not x < xs[-1]:
            raise wt.error(next(k for k in wt.data if k.startswith("x_")),
                           f"wheels front to rear: {wt.key('x')} behind wheel {i}", x)
        xs.append(x)
        weight = wt.quantity("weight", _FORCE, optional=True, check=_positive)
        parts = {}
        for kind in ("spring", "damper", "tire"):
            if not wt.has(kind):
                allowed = {"spring": "a table or \"previous\"",
                           "damper": "a table, \"previous\" or \"none\"",
                           "tire": "a table or \"previous\""}[kind]
                raise wt.error(kind, allowed)
            v = wt.data[kind]
            if isinstance(v, str):
                wt.raw(kind)
                ok = ("previous", "none") if kind == "damper" else ("previous",)
                if v not in ok:
                    raise wt.error(kind, " or ".join(f'"{o}"' for o in ok) + " or a table", v)
                if v == "previous" and i == 0:
                    raise wt.error(kind, "a table: wheel 1 has no previous wheel", v)
                if kind == "damper" and v == "previous" and not have_damper:
                    raise wt.error(kind, "a table or \"none\": no damper given before", v)
                parts[kind] = None if v == "previous" else v
            else:
                parts[kind] = wt.table(kind)
        spring = None if parts["spring"] is None else _spec_curve(parts["spring"], True)
        damper = parts["damper"]
        one_way = False
        if isinstance(damper, _Table):
            if damper.has("one_way"):
                ow = damper.raw("one_way")
                if not isinstance(ow, bool):
                    raise damper.error("one_way", "true or false", ow)
                one_way = ow
            damper = _spec_curve(damper, False)
            have_damper = True
        elif damper is None:
            one_way = next(w.one_way for w in reversed(wheels) if w.damper != "none")
        kt = ct = None
        if isinstance(parts["tire"], _Table):
            tt = parts["tire"]
            kt = tt.quantity("rate", _RATE, check=_positive)
            ct = tt.quantity("damping", _DAMPING, default=0.0, check=_nonneg)
            tt.finish()
        wt.finish()
        wheels.append(WheelData(x=x, spring=spring, damper=damper, one_way=one_way,
                                tire_rate=kt, tire_damping=ct, weight=weight))
    given = [w.weight is not None for w in wheels]
    if any(given) and not all(given):
        raise wtabs[given.index(False)].error("weight_lb",
                                              "a weight on every wheel, or on none")
    if all(given) and abs(math.fsum(w.weight for w in wheels) - wu / 2) > 1e-3 * wu / 2:
        raise wtabs[0].error("weight_lb", f"wheel weights summing to half the unsprung "
                             f"weight ({wu / 2:g} lb)", [w.weight for w in wheels])
    tandems: list[tuple[int, float]] = []
    if top.has("tandem"):
        for tt in top.tables("tandem"):
            if not tt.has("front_wheel"):
                raise tt.error("front_wheel", "the front wheel number of the pair (1-based)")
            front = tt.integer("front_wheel") - 1
            inertia = tt.quantity("pitch_inertia", _INERTIA, check=_positive)
            reason = check_tandems([*tandems, (front, inertia)], len(wheels))
            if reason:
                raise tt.error("front_wheel", reason, front + 1)
            tt.finish()
            tandems.append((front, inertia))
    sprocket = hitch = None
    if top.has("sprocket"):
        st = top.table("sprocket")
        sprocket = (st.quantity("clearance", _LENGTH, check=_positive),
                    st.quantity("x", _LENGTH), st.quantity("rate", _RATE, check=_nonneg))
        st.finish()
    if top.has("hitch"):
        ht = top.table("hitch")
        hitch = (ht.quantity("x", _LENGTH), ht.quantity("rate", _RATE, check=_nonneg),
                 ht.quantity("damping", _DAMPING, check=_nonneg))
        ht.finish()
    top.finish()
    return assemble(name=name.strip(), sprung_weight=ws, unsprung_weight=wu,
                    pitch_inertia=jj, driver_x=dx, driver_y=dy, wheels=wheels,
                    tandems=tandems, rolling_radius=radius, sprocket=sprocket, hitch=hitch)


def read_spec(path: str | Path) -> Vehicle:
    """Read a TOML vehicle spec (``ridejax create --from spec.toml``).

    Every number's key ends in its unit: ``sprung_weight_lb``, ``x_in``,
    ``initial_slope_lb_per_in``, ``breakpoints_in_lb = [[0, 0], [10, 1430]]``.  Lengths
    take ``in, ft, mm, m``; forces ``lb, n``; inertia ``slug_ft2, kg_m2``; rates
    ``lb_per_in, lb_per_ft, n_per_mm, n_per_m``; damping ``lb_s_per_in, lb_s_per_ft,
    n_s_per_mm, n_s_per_m``; damper velocities ``in_per_s, ft_per_s, mm_per_s,
    m_per_s``.  ``ridejax/data/m151a1.toml`` is the Appendix I jeep, commented.

    Raises:
        InputError: naming the file and the TOML key.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError("an existing TOML spec file", file=str(p)) from None
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"a readable UTF-8 text file ({e})", file=str(p)) from None
    return parse_spec(text, file=str(p))
