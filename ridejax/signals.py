"""Any signal of a run by name (TR 12413's BANALYZE, Table 1): :func:`signal`, and the
OTHER combinations of up to three record items, :func:`other_signal`.

The names, the units and the *about static* convention are described in
:mod:`ridejax.analyze`.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Sequence

import numpy as np

from .errors import InputError
from .run_record import RunRecord

__all__ = [
    "MAX_OTHER_ITEMS",
    "MAX_SIGNAL",
    "SIGNAL_HELP",
    "Signal",
    "signal",
    "other_signal",
    "parse_other",
    "unit_text",
    "with_static",
]


MAX_OTHER_ITEMS = 3

SIGNAL_HELP = (
    "SIGNALS: CG VERTICAL ACCELERATION|VELOCITY|DISPLACEMENT; CG PITCH [ACCELERATION|"
    "VELOCITY|DISPLACEMENT]; DRIVER VERTICAL ...; POINT X,Y VERTICAL ... (X forward, "
    "Y up, inches from the CG); WHEEL N VERTICAL ACCELERATION|VELOCITY|POSITION; WHEEL N "
    "PROFILE; WHEEL N SPRING DEFLECTION; WHEEL N DAMPER VELOCITY; WHEEL N TIRE "
    "DEFLECTION; ITEM K; OTHER.  Add 'IN INCHES' for lengths in inches, 'ABOUT STATIC' "
    "for a displacement about its static value.  LIST shows the record items."
)


@dataclasses.dataclass(frozen=True)
class Signal:
    """One signal of a run.

    Attributes:
        values: ``(n,)`` samples at the record's times.
        label: name shown on every table and plot (upper case, as in 1978).
        units: units of ``values``.
        definition: how it was built from the record items.
        vertical_acceleration: a vertical acceleration (absorbed power applies when
            ``units`` is ft/s^2).
        static_value: the signal at the static equilibrium the run starts from, in
            ``units`` (None: the record has no ``static_q``); for a signal ``about
            static``, the value subtracted.
        about_static: the static value has been subtracted.
    """

    values: np.ndarray
    label: str
    units: str
    definition: str
    vertical_acceleration: bool = False
    static_value: float | None = None
    about_static: bool = False

    @property
    def displacement(self) -> bool:
        """A displacement (units not a rate): its statistics depend on the reference."""
        return "/s" not in unit_text(self.units)

    @property
    def heading(self) -> str:
        return f"{self.label} ({self.units})"


# -- signals by name --------------------------------------------------------------------

_ABBREV = {"accel": "acceleration", "acc": "acceleration", "vel": "velocity",
           "disp": "displacement", "pos": "position", "deflection": "deflection"}
_MOTION = {"acceleration": 0, "velocity": 1, "displacement": 2, "position": 2}
_LEN_UNITS = {0: "ft/s^2", 1: "ft/s", 2: "ft"}
_IN_UNITS = {0: "in/s^2", 1: "in/s", 2: "in"}
_ANG_UNITS = {0: "rad/s^2", 1: "rad/s", 2: "rad"}


def _normalise(name: str) -> tuple[str, bool, bool]:
    t = " ".join(name.strip().lower().replace("_", " ").split())
    inches = about = False
    for _ in range(2):  # "... in inches about static" or "... about static in inches"
        if t.endswith(" about static"):
            t, about = t[: -len(" about static")].strip(), True
        for tail in (" in inches", " (in)", " in in", " inches"):
            if t.endswith(tail):
                t, inches = t[: -len(tail)].strip(), True
                break
    words = [_ABBREV.get(w.rstrip("."), w) for w in t.split(" ")]
    return " ".join(words), inches, about


def unit_text(u: str) -> str:
    """Units compared loosely: 'ft/sec^2', 'ft/s**2', 'FT/S2' are one."""
    t = u.strip().lower().replace(" ", "").replace("sec", "s").replace("**", "^")
    t = t.replace("/s/s", "/s^2").replace("s2", "s^2").replace("^^", "^")
    return t


def _check_wheel(rec: RunRecord, k: int) -> int:
    if not 1 <= k <= rec.n_wheels:
        raise InputError(f"a wheel number 1 to {rec.n_wheels}", field="signal", value=k)
    return k


def _attachment(rec: RunRecord, i: int) -> tuple[np.ndarray, np.ndarray, str]:
    """Height (ft), rate (ft/s) of wheel ``i``'s (1-based) suspension attachment, and how."""
    z, zd, th, thd = rec.item(3), rec.item(2), rec.item(6), rec.item(5)
    d = rec.data
    fronts = [int(f) for f in np.asarray(d["tandem_front"]).ravel()]
    j = i - 1
    for k, f in enumerate(fronts):
        if j in (f, f + 1):
            sign = 1.0 if j == f else -1.0
            px = float(np.asarray(d["tandem_pivot_x_ft"]).ravel()[k])
            arm = float(np.asarray(d["tandem_arm_ft"]).ravel()[k])
            phi = np.asarray(d["tandem_pitch_rad"], float)[:, k]
            phid = np.gradient(phi, rec.dt, edge_order=2)
            h = z + px * np.sin(th) + sign * arm * np.sin(phi)
            hd = zd + px * np.cos(th) * thd + sign * arm * np.cos(phi) * phid
            how = (f"item 3 + {px:.4f} ft sin(item 6) {'+' if sign > 0 else '-'} "
                   f"{arm:.4f} ft sin(tandem {k + 1} pitch) (beam end)")
            return h, hd, how
    x = float(np.asarray(d["wheel_x_ft"]).ravel()[j])
    return z + x * np.sin(th), zd + x * np.cos(th) * thd, f"item 3 + {x:.4f} ft sin(item 6)"


def _point(rec: RunRecord, x_ft: float, y_ft: float, m: int) -> np.ndarray:
    z, zd, zdd = rec.item(3), rec.item(2), rec.item(1)
    th, thd, thdd = rec.item(6), rec.item(5), rec.item(4)
    s, c = np.sin(th), np.cos(th)
    if m == 2:
        return z + x_ft * s + y_ft * (c - 1.0)
    if m == 1:
        return zd + (x_ft * c - y_ft * s) * thd
    return zdd + x_ft * (c * thdd - s * thd**2) - y_ft * (s * thdd + c * thd**2)


def signal(rec: RunRecord, name: str, *, inches: bool = False,
           about_static: bool = False) -> Signal:
    """The signal called ``name`` (see the module docstring).

    Args:
        rec: the run.
        name: e.g. ``"wheel 1 spring deflection"``, ``"point 44,0 vertical accel"``.
        inches: lengths in inches (also set by a trailing ``in inches``).
        about_static: subtract the static value (also set by a trailing ``about
            static``).

    Raises:
        InputError: an unknown name, a wheel or item the record does not have, or
            ``about static`` for a record without its static state.
    """
    _, inch_tail, about_tail = _normalise(name)
    static_rec = rec.static_record()
    sig = _signal(rec, name, inches=inches or inch_tail)
    value = None if static_rec is None else float(
        _signal(static_rec, name, inches=inches or inch_tail).values[0])
    return with_static(sig, value, about_static or about_tail)


def with_static(sig: Signal, value: float | None, about: bool) -> Signal:
    sig = dataclasses.replace(sig, static_value=value)
    if not about:
        return sig
    if value is None:
        raise InputError("a record with its static state (key static_q) for 'about static'",
                         field="signal", value=sig.label)
    return dataclasses.replace(
        sig, values=sig.values - value, label=f"{sig.label} ABOUT STATIC",
        definition=f"{sig.definition} - ({value:.6g}, its static value)", about_static=True)


def _signal(rec: RunRecord, name: str, *, inches: bool = False) -> Signal:
    t, inch_tail, _ = _normalise(name)
    inches = inches or inch_tail
    scale = 12.0 if inches else 1.0
    lu = _IN_UNITS if inches else _LEN_UNITS
    mot = r"(acceleration|velocity|displacement|position)"

    def lin(values, m, label, how, vertical=True):
        return Signal(values * scale, label, lu[m], how + (" x 12" if inches else ""),
                      vertical and m == 0)

    if m := re.fullmatch(r"(?:cg )?pitch(?: (acceleration|velocity|displacement|angle))?", t):
        k = _MOTION.get(m.group(1) or "displacement", 2)
        word = ["ACCELERATION", "VELOCITY", "DISPLACEMENT"][k]
        return Signal(rec.item(4 + k), f"CG PITCH {word}", _ANG_UNITS[k], f"item {4 + k}")
    if m := re.fullmatch(rf"cg (?:vertical )?{mot}", t):
        k = _MOTION[m.group(1)]
        word = ["ACCELERATION", "VELOCITY", "DISPLACEMENT"][k]
        return lin(rec.item(1 + k), k, f"CG VERTICAL {word}", f"item {1 + k}")
    num = r"(-?\d+(?:\.\d*)?|-?\.\d+)"
    pm = re.fullmatch(rf"(?:hull )?point (?:x=)?{num}(?:,| |, )(?:y=)?{num} (?:vertical )?{mot}", t)
    dm = re.fullmatch(rf"driver(?:'s)?(?: station)? (?:vertical )?{mot}", t)
    if pm or dm:
        if pm:
            x_ft, y_ft, word = float(pm.group(1)) / 12.0, float(pm.group(2)) / 12.0, pm.group(3)
            where = f"POINT X={float(pm.group(1)):g} IN, Y={float(pm.group(2)):g} IN"
        else:
            x_ft, y_ft = float(rec.data["driver_x_ft"]), float(rec.data["driver_y_ft"])
            word, where = dm.group(1), "DRIVER"
        k = _MOTION[word]
        how = {2: "item 3 + X sin(item 6) + Y (cos(item 6) - 1)",
               1: "item 2 + (X cos(item 6) - Y sin(item 6)) item 5",
               0: "item 1 + X (cos th item 4 - sin th item 5^2) - Y (sin th item 4 + "
                  "cos th item 5^2), th = item 6"}[k]
        how += f"; X = {x_ft:.4f} ft, Y = {y_ft:.4f} ft"
        label = f"{where} VERTICAL {['ACCELERATION', 'VELOCITY', 'DISPLACEMENT'][k]}"
        return lin(_point(rec, x_ft, y_ft, k), k, label, how)
    if m := re.fullmatch(rf"wheel (\d+) (?:vertical )?{mot}", t):
        i = _check_wheel(rec, int(m.group(1)))
        k = _MOTION[m.group(2)]
        item = 4 * i + 3 + k
        word = ["ACCELERATION", "VELOCITY", "POSITION"][k]
        return lin(rec.item(item), k, f"WHEEL {i} VERTICAL {word}", f"item {item}")
    if m := (re.fullmatch(r"wheel (\d+) profile(?: height)?", t)
             or re.fullmatch(r"profile(?: height)? (?:under|beneath|at) wheel (\d+)", t)):
        i = _check_wheel(rec, int(m.group(1)))
        return lin(rec.item(4 * i + 6), 2, f"PROFILE HEIGHT BENEATH WHEEL {i}",
                   f"item {4 * i + 6}", vertical=False)
    if m := (re.fullmatch(r"wheel (\d+) (?:spring|suspension) deflection", t)
             or re.fullmatch(r"wheel (\d+) to chassis displacement", t)):
        i = _check_wheel(rec, int(m.group(1)))
        h, _, how = _attachment(rec, i)
        return lin(rec.item(4 * i + 5) - h, 2, f"WHEEL {i} SPRING DEFLECTION (JOUNCE +)",
                   f"item {4 * i + 5} - ({how})", vertical=False)
    if m := re.fullmatch(r"wheel (\d+) (?:damper|shock absorber|shock) velocity", t):
        i = _check_wheel(rec, int(m.group(1)))
        _, hd, how = _attachment(rec, i)
        how = how.replace("item 3", "item 2").replace("sin(item 6)", "cos(item 6) item 5")
        how = how.replace("sin(tandem", "cos(tandem").replace("pitch) (beam end)",
                                                              "pitch) d/dt(tandem pitch)")
        return lin(rec.item(4 * i + 4) - hd, 1, f"WHEEL {i} DAMPER VELOCITY (JOUNCE +)",
                   f"item {4 * i + 4} - ({how})", vertical=False)
    if m := re.fullmatch(r"wheel (\d+) tire deflection", t):
        i = _check_wheel(rec, int(m.group(1)))
        return lin(rec.item(4 * i + 6) - rec.item(4 * i + 5), 2,
                   f"WHEEL {i} TIRE DEFLECTION (COMPRESSION +)",
                   f"item {4 * i + 6} - item {4 * i + 5}", vertical=False)
    if m := re.fullmatch(r"item (\d+)", t):
        k = int(m.group(1))
        if not 1 <= k <= rec.n_items:
            raise InputError(f"an item number 1 to {rec.n_items}", field="signal", value=k)
        desc, units = rec.item_name(k)
        if inches:
            raise InputError("'item K' as stored (ft, rad): use OTHER with a scale factor "
                             "of 12 for inches", field="signal", value=name)
        vertical = "vertical acceleration" in desc.lower()
        return Signal(rec.item(k), desc.upper(), units, f"item {k}", vertical)
    raise InputError("a signal name such as 'wheel 1 spring deflection', 'cg vertical "
                     "acceleration', 'point 44,0 vertical displacement', 'item 9' (see "
                     "--list)", field="signal", value=name)


# -- OTHER ------------------------------------------------------------------------------

_TERM = re.compile(
    r"\s*([+-])?\s*(?:(\d+(?:\.\d*)?(?:[eE][+-]?\d+)?|\.\d+(?:[eE][+-]?\d+)?)\s*\*\s*)?"
    r"(?:item\s*|#)(\d+)\s*", re.IGNORECASE)


def parse_other(text: str) -> list[tuple[int, float]]:
    """``"12*item9 - 12*item3"`` -> ``[(9, 12.0), (3, -12.0)]``, without ``eval``.

    Grammar: up to three terms joined by ``+`` or ``-``; a term is an optional
    ``SCALE *`` and an item ``itemK`` (or ``#K``), K the 1-based Table 1 number.

    Raises:
        InputError: text that is not such a combination.
    """
    s = text.strip()
    pos, terms = 0, []
    while pos < len(s):
        m = _TERM.match(s, pos)
        if not m or m.end() == pos or (terms and m.group(1) is None):
            raise InputError("a combination like '12*item9 - 12*item3' (up to three items, "
                             "each with an optional scale factor)", field="OTHER",
                             value=s[pos:] or s)
        sign = -1.0 if m.group(1) == "-" else 1.0
        scale = float(m.group(2)) if m.group(2) else 1.0
        terms.append((int(m.group(3)), sign * scale))
        pos = m.end()
    if not 1 <= len(terms) <= MAX_OTHER_ITEMS:
        raise InputError(f"1 to {MAX_OTHER_ITEMS} items", field="OTHER", value=text)
    return terms


MAX_SIGNAL = 1e100
"""Largest |value| of an OTHER signal: its squares (RMS, PSD, absorbed power) must stay
finite for any record length."""


def other_signal(rec: RunRecord, terms: Sequence[tuple[int, float]], label: str,
                 units: str, *, about_static: bool = False) -> Signal:
    """OTHER: ``sum(scale * item)`` over up to three ``(item, scale)`` terms.

    The user answers for the units (the record is in ft, rad, s: a factor of 12 gives
    inches).  It counts as a vertical acceleration for absorbed power when every item
    is an acceleration (vertical, or pitch scaled by a lever arm) and ``units`` is
    ft/s^2.
    """
    if not 1 <= len(terms) <= MAX_OTHER_ITEMS:
        raise InputError(f"1 to {MAX_OTHER_ITEMS} items", field="OTHER", value=len(terms))
    for k, s in terms:
        if not 1 <= k <= rec.n_items:
            raise InputError(f"item numbers 1 to {rec.n_items}", field="OTHER", value=k)
        if not math.isfinite(s):
            raise InputError("finite scale factors", field="OTHER", value=s)
    if not label.strip():
        raise InputError("a label for the signal", field="OTHER label")
    values = np.zeros(rec.record.shape[0])
    with np.errstate(over="ignore", invalid="ignore"):
        for k, s in terms:
            values = values + s * rec.item(k)
    how = " + ".join(f"{s:g} x item {k}" for k, s in terms).replace("+ -", "- ")
    if not np.all(np.isfinite(values)):  # e.g. 1e308*item1 overflows
        raise InputError("scale factors that keep the signal finite", field="OTHER",
                         value=how)
    if np.max(np.abs(values)) > MAX_SIGNAL:  # 1e200*item1: its square overflows
        raise InputError(f"a signal within +-{MAX_SIGNAL:g} (its squares, RMS, PSD and "
                         "absorbed power must stay finite)", field="OTHER", value=how)
    accel = all("acceleration" in rec.item_name(k)[0].lower() for k, _ in terms)
    vertical = accel and any("vertical" in rec.item_name(k)[0].lower() for k, _ in terms)
    static_rec = rec.static_record()
    static = None
    if static_rec is not None:
        static = float(math.fsum(s * static_rec.item(k)[0] for k, s in terms))
    sig = Signal(values, label.strip().upper(), units.strip() or "-", how,
                 vertical and unit_text(units) == "ft/s^2")
    return with_static(sig, static, about_static)
