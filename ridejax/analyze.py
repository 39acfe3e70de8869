"""BANALYZE: any signal of a run, by name, and its statistics, PSD, histogram and plots.

TR 12413's post-processor read the BVRIDE binary file and let the engineer ask for a
signal "in terms he can understand", built it as a linear combination of the stored
items (Table 1), and labelled it on every output.  This module reads the ``.npz`` record
of :func:`ridejax.run.save_record` and does the same.

Signals by name (case and spacing free; ``accel``, ``vel``, ``disp``, ``pos`` abbreviate):

* ``cg vertical acceleration|velocity|displacement`` (items 1-3);
  ``cg pitch [acceleration|velocity|displacement]`` (items 4-6, rad);
* ``driver vertical ...`` and ``point X,Y vertical ...``: a point on the hull ``X``
  inches forward of and ``Y`` inches above the CG, exact rigid-body kinematics
  (displacement ``z + X sin(theta) + Y (cos(theta) - 1)``: zero in the reference
  configuration, like item 3);
* ``wheel N vertical acceleration|velocity|position`` (items 4N+3..4N+5),
  ``wheel N profile`` / ``profile under wheel N`` (item 4N+6);
* ``wheel N spring deflection`` (also ``wheel N to chassis displacement``): wheel
  position minus the suspension attachment height, jounce positive; for a tandem wheel
  the attachment is its end of the beam; ``wheel N damper velocity``: its rate (a
  tandem beam's pitch rate is not in the record and is differentiated from its pitch,
  second-order central differences); ``wheel N tire deflection``: profile minus wheel;
* ``item K``: one record item as stored; OTHER (:func:`other_signal`): up to three
  items with scale factors, a label and units, e.g. ``12*item9 - 12*item3``.

A trailing ``in inches`` (or ``(in)``) gives lengths in inches (in, in/s, in/s^2); the
default is the record's ft.  Absorbed power is computed only for a vertical
acceleration in ft/s^2, as the report warns.

**About static or absolute.**  A displacement (any signal whose units are not a rate:
ft, in, rad) is absolute, measured from the model's zero (springs and tires undeflected
on ground at 0): the jeep's CG displacement sits near -5.9 in at rest, and its mean and
RMS carry that offset.  Its statistics say so and give the static value: the signal
evaluated at the static equilibrium the run starts from (the record's ``static_q``, at
rest on the level ground under the wheels at t = 0).  A trailing ``about static`` (or
``--about-static``) subtracts it: the motion about the static position.  Rates and
accelerations are zero at static, so theirs are the same either way.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import math
import re
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from ._io import atomic_write_text
from .asker import Asker, DialogueEnded, Reject
from .errors import InputError

__all__ = [
    "RunRecord",
    "Signal",
    "signal",
    "other_signal",
    "parse_other",
    "statistics",
    "psd_table",
    "histogram",
    "absorbed_power",
    "PrintReport",
    "SIGNAL_HELP",
    "run_menu",
    "write_csv",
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

_REQUIRED = ("record", "t", "item_names", "item_units", "vehicle_name", "terrain_label",
             "sample_rate_hz", "speed_mph", "wheel_x_ft", "driver_x_ft", "driver_y_ft",
             "tandem_pitch_rad", "tandem_front", "tandem_arm_ft", "tandem_pivot_x_ft")


def _check_record(data: dict, file: str) -> None:
    """Refuse a damaged record file: shapes, names, units, sample rate, non-finite samples."""

    def bad(expected, field, value=None):
        return InputError(expected, file=file, field=field, value=value)

    def numeric(key, ndim=None):
        a = np.asarray(data[key])
        if a.dtype.kind not in "iuf":
            raise bad(f"real numbers (found {a.dtype})", key)
        if ndim is not None and a.ndim != ndim:
            raise bad(f"an array of {ndim} dimension(s)", key, a.shape)
        if not np.all(np.isfinite(a)):
            idx = np.argwhere(~np.isfinite(a))[0]
            where = ", ".join(str(int(i)) for i in idx)
            raise bad(f"finite numbers (a non-finite value at index [{where}])", key,
                      a[tuple(idx)].item())
        return a

    wx = numeric("wheel_x_ft", 1)
    nw = wx.size
    rec = numeric("record", 2)
    n_items = 6 + 4 * nw
    if rec.shape[1] != n_items or rec.shape[0] < 2:
        raise bad(f"a record of shape (n >= 2, {n_items}) for {nw} wheels", "record", rec.shape)
    n = rec.shape[0]
    t = numeric("t", 1)
    if t.size != n:
        raise bad(f"{n} sample times, one per record row", "t", t.shape)
    if not np.all(np.diff(t) > 0):
        raise bad("increasing sample times", "t")
    rate = numeric("sample_rate_hz", 0)
    if not float(rate) > 0:
        raise bad("a sample rate > 0 (Hz)", "sample_rate_hz", float(rate))
    if not np.allclose(np.diff(t), 1.0 / float(rate), rtol=1e-6, atol=0.0):
        raise bad(f"sample times {1.0 / float(rate):g} s apart (sample_rate_hz = "
                  f"{float(rate):g})", "t")
    for key in ("item_names", "item_units"):
        a = np.asarray(data[key])
        if a.dtype.kind not in "US" or a.shape != (n_items,):
            raise bad(f"{n_items} texts, one per record item", key, f"{a.dtype} {a.shape}")
    for key in ("vehicle_name", "terrain_label"):
        a = np.asarray(data[key])
        if a.dtype.kind not in "US" or a.ndim != 0:
            raise bad("one text", key, f"{a.dtype} {a.shape}")
    numeric("speed_mph", 0)
    # Optional (the static state; a record without a usable one has no static rows), but
    # never text: a number of any size is the static rows' business, a text the file's.
    if "static_q" in data and np.asarray(data["static_q"]).dtype.kind not in "iuf":
        raise bad(f"real numbers (found {np.asarray(data['static_q']).dtype})", "static_q")
    numeric("driver_x_ft", 0)
    numeric("driver_y_ft", 0)
    front = np.asarray(data["tandem_front"])
    nt = front.size
    if front.dtype.kind not in "iu" or front.ndim != 1 or np.any(front < 0) or np.any(
            front > nw - 2):
        raise bad(f"tandem front-wheel indices from 0 to {nw - 2}", "tandem_front")
    for key in ("tandem_arm_ft", "tandem_pivot_x_ft"):
        if numeric(key, 1).size != nt:
            raise bad(f"{nt} values, one per tandem", key)
    for key in ("tandem_pitch_rad", "tandem_pitch_rate_radps", "tandem_pitch_accel_radps2"):
        if key in data and numeric(key, 2).shape != (n, nt):
            raise bad(f"an array of shape ({n}, {nt})", key, np.asarray(data[key]).shape)


@dataclasses.dataclass(frozen=True)
class RunRecord:
    """A run's record file (:func:`ridejax.run.save_record`), ready to analyze.

    Attributes:
        path: the file.
        data: its arrays by key (see ``save_record``); ``record`` is ``(n, 6 + 4 N)``
            in Table 1 order, ft / rad / s.
    """

    path: str
    data: dict

    @classmethod
    def load(cls, path: str | Path) -> RunRecord:
        from .run import load_record

        data = load_record(path)
        missing = [k for k in _REQUIRED if k not in data]
        if missing:
            raise InputError(f"a ridejax record file (keys {', '.join(missing)} missing)",
                             file=str(path))
        _check_record(data, str(path))
        return cls(str(path), data)

    @property
    def record(self) -> np.ndarray:
        return np.asarray(self.data["record"], float)

    def item(self, k: int) -> np.ndarray:
        """Table 1 item ``k`` (1-based)."""
        return self.record[:, k - 1]

    @property
    def n_items(self) -> int:
        return self.record.shape[1]

    @property
    def n_wheels(self) -> int:
        return int(np.asarray(self.data["wheel_x_ft"]).size)

    @property
    def t(self) -> np.ndarray:
        return np.asarray(self.data["t"], float)

    @property
    def dt(self) -> float:
        return 1.0 / float(self.data["sample_rate_hz"])

    @property
    def vehicle_name(self) -> str:
        return str(self.data["vehicle_name"])

    @property
    def terrain_label(self) -> str:
        return str(self.data["terrain_label"])

    @property
    def speed_mph(self) -> float:
        return float(self.data["speed_mph"])

    def static_record(self) -> RunRecord | None:
        """The run at its static state: three equal rows, at rest (None: no ``static_q``).

        Positions from ``static_q`` (the state the run starts from), rates and
        accelerations 0, profile heights those under the wheels at t = 0 (the level
        ground the vehicle starts on).
        """
        if "static_q" not in self.data:
            return None
        q = np.asarray(self.data["static_q"], float).ravel()
        nw = self.n_wheels
        if q.size < 2 + nw or not np.all(np.isfinite(q)):
            return None
        row = np.zeros(self.n_items)
        row[2], row[5] = q[0], q[1]
        for i in range(nw):
            row[4 * (i + 1) + 4] = q[2 + i]  # item 4N+5: wheel N position
            row[4 * (i + 1) + 5] = self.record[0, 4 * (i + 1) + 5]  # item 4N+6: profile
        data = dict(self.data)
        data["record"] = np.stack([row, row, row])  # np.gradient's second order needs 3
        data["t"] = np.array([0.0, self.dt, 2.0 * self.dt])
        nt = np.asarray(self.data["tandem_front"]).size
        phi = q[2 + nw:2 + nw + nt] if q.size >= 2 + nw + nt else np.zeros(nt)
        data["tandem_pitch_rad"] = np.stack([phi, phi, phi])
        return RunRecord(self.path, data)

    def item_name(self, k: int) -> tuple[str, str]:
        return str(self.data["item_names"][k - 1]), str(self.data["item_units"][k - 1])

    def title(self) -> str:
        """The report's plot heading: vehicle, then speed and terrain."""
        return f"{self.vehicle_name}\n{self.speed_mph:.1f} MPH {self.terrain_label}"

    def identification(self) -> list[str]:
        name = str(self.data.get("terrain_name", ""))
        n = self.record.shape[0]
        length = float(self.data.get("length_of_run_s", (n - 1) * self.dt))
        return [
            f"RECORD FILE {self.path}",
            f"VEHICLE IDENTIFICATION {self.vehicle_name}",
            f"TERRAIN {self.terrain_label}" + (f" ({name})" if name else ""),
            f"VEHICLE VELOCITY = {self.speed_mph:.1f} MPH",
            f"LENGTH OF RUN = {length:.2f} SEC., {n} SAMPLES AT "
            f"{1.0 / self.dt:.0f} HZ",
        ]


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
        return "/s" not in _unit_text(self.units)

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


def _unit_text(u: str) -> str:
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
    return _with_static(sig, value, about_static or about_tail)


def _with_static(sig: Signal, value: float | None, about: bool) -> Signal:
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
                 vertical and _unit_text(units) == "ft/s^2")
    return _with_static(sig, static, about_static)


# -- processing -------------------------------------------------------------------------


def statistics(sig: Signal) -> dict:
    """``n, min, max, mean, rms`` (rms = sqrt(mean(x^2)), about zero, as in 1978)."""
    x = np.asarray(sig.values, float)
    return {"n": int(x.size), "min": float(np.min(x)), "max": float(np.max(x)),
            "mean": float(np.mean(x)), "rms": float(np.sqrt(np.mean(x * x)))}


def psd_table(sig: Signal, dt: float) -> tuple[np.ndarray, np.ndarray, float]:
    """One-sided periodogram of the signal (:func:`ridejax.metrics.psd`).

    Returns:
        ``(f_hz, S, df)``: frequencies (Hz), PSD (units^2/Hz) and the frequency
        resolution ``df = 1 / (n dt)`` (Hz).  ``sum(S) * df`` is the signal's variance.
    """
    from . import metrics

    f, s = metrics.psd(np.asarray(sig.values, float), float(dt))
    n = np.asarray(sig.values).size
    return np.asarray(f, float), np.asarray(s, float), 1.0 / (n * dt)


def histogram(sig: Signal, bins: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """``(edges (bins + 1,), counts (bins,))``: equal bins from the minimum to the maximum."""
    if not 1 <= int(bins) <= 1000:
        raise InputError("1 to 1000 bins", field="bins", value=bins)
    counts, edges = np.histogram(np.asarray(sig.values, float), bins=int(bins))
    return edges, counts


def absorbed_power(sig: Signal, dt: float) -> tuple[float, float]:
    """Driver-style absorbed power of a vertical acceleration, W: (time route, PSD route).

    Raises:
        InputError: the signal is not a vertical acceleration in ft/s^2 (the weighting
            is defined for that input only; TR 12413: "the results ... will have their
            normal significance only if the signal specified represents a vertical
            acceleration in ft/sec^2").
    """
    from . import metrics

    if not (sig.vertical_acceleration and _unit_text(sig.units) == "ft/s^2"):
        raise InputError(
            "a vertical acceleration in ft/s^2 for absorbed power (the weighting is "
            f"defined for that input only); this signal is {sig.label} in {sig.units}",
            field="absorbed power")
    x = np.asarray(sig.values, float)
    return (float(metrics.absorbed_power_w(x, float(dt))),
            float(metrics.absorbed_power_psd_w(x, float(dt))))


def write_csv(rec: RunRecord, sig: Signal, path: str | Path) -> Path:
    """The signal against time, ``t_s,<label> (<units>)``, written atomically."""
    head = f"t_s,{sig.heading.replace(',', ';')}"
    body = "\n".join(f"{t:.6f},{v:.10g}" for t, v in zip(rec.t, sig.values, strict=True))
    return atomic_write_text(path, f"{head}\n{body}\n")


# -- the PRINT report -------------------------------------------------------------------


class PrintReport:
    """The PRINT file: run identification, then each signal and every table asked for.

    Each signal section opens with its identification and the limited statistics
    (n, min, max, mean); the RMS is added when statistics, PSD or absorbed power ran,
    as in 1978.  The whole file is rewritten atomically after every addition, so it is
    complete up to the last option even if the session ends abruptly.  An existing PRINT
    file is appended to, as the 1978 program's PRINT file was: what it held is kept,
    and this session follows it.
    """

    def __init__(self, rec: RunRecord, path: str | Path):
        self.rec = rec
        self.path = Path(path)
        self._before = ""
        if self.path.is_file():
            try:
                old = self.path.read_text(encoding="utf-8", errors="replace")
            except OSError as e:
                raise InputError(f"a readable PRINT file to append to ({e.strerror})",
                                 file=str(self.path), field="--print") from None
            self._before = old if not old or old.endswith("\n") else old + "\n"
            if self._before:
                self._before += "\n"
        stamp = _dt.datetime.now().strftime("%Y-%m-%d %H:%M")
        self.lines = [f"RIDEJAX ANALYZE (BANALYZE) PRINT FILE  {stamp}", "",
                      *rec.identification()]

    def section(self, sig: Signal) -> None:
        st = statistics(sig)
        self.lines += ["", "-" * 72, f"SIGNAL {sig.heading}", f"  = {sig.definition}",
                       f"  N = {st['n']}   MIN = {st['min']:.6g}   MAX = {st['max']:.6g}   "
                       f"MEAN = {st['mean']:.6g}  {sig.units}"]
        self.write()

    def add(self, lines: Sequence[str]) -> None:
        self.lines += ["", *lines]
        self.write()

    def write(self) -> Path:
        return atomic_write_text(self.path, self._before + "\n".join(self.lines) + "\n")


def reference_line(sig: Signal) -> str | None:
    """Whether a displacement's statistics are about static or absolute (None: a rate)."""
    if not sig.displacement:
        return None
    if sig.about_static:
        return (f"  ABOUT STATIC: the static value {sig.static_value:.6g} {sig.units} (at rest "
                "at the start of the run) is subtracted")
    known = ("" if sig.static_value is None else
             f"; the static value is {sig.static_value:.6g} {sig.units}")
    return (f"  ABSOLUTE: from the model's zero (springs and tires undeflected){known}; "
            f"ask '{sig.label} ABOUT STATIC' for the motion about it")


def stats_lines(sig: Signal) -> list[str]:
    st = statistics(sig)
    ref = reference_line(sig)
    return [f"STATISTICS OF {sig.heading}", *([ref] if ref else []),
            f"  NUMBER OF SAMPLES {st['n']}",
            f"  MINIMUM {st['min']:.6g}", f"  MAXIMUM {st['max']:.6g}",
            f"  MEAN    {st['mean']:.6g}", f"  RMS     {st['rms']:.6g}"]


def psd_lines(sig: Signal, dt: float, fmax: float) -> list[str]:
    f, s, df = psd_table(sig, dt)
    n = np.asarray(sig.values).size
    area = float(np.sum(s) * df)
    amp = np.sqrt(np.where((f == 0) | ((n % 2 == 0) & (f == f[-1])), 1.0, 2.0) * s * df)
    keep = f <= fmax
    lines = [f"PSD OF {sig.heading}",
             f"  periodogram, rectangular window, mean removed; {n} samples at "
             f"{1.0 / dt:.0f} Hz",
             f"  FREQUENCY RESOLUTION DF = 1/(N DT) = {df:.6g} HZ; listed 0 to {fmax:g} HZ "
             f"({int(keep.sum())} lines)",
             f"  AREA (ALL FREQUENCIES) = {area:.6g} ({sig.units})^2 = the variance "
             f"(standard deviation {math.sqrt(area):.6g} {sig.units})",
             f"  RMS {statistics(sig)['rms']:.6g} {sig.units} (about zero"
             + (", which includes the mean" if sig.displacement and not sig.about_static
                else "") + ")",
             "  AMPLITUDE: of the sine with the power of that line, sqrt(2 S df)",
             f"  {'FREQ (HZ)':>12}{'PSD (' + sig.units + ')^2/HZ':>24}"
             f"{'AMPLITUDE (' + sig.units + ')':>22}"]
    lines += [f"  {fk:12.4f}{sk:24.6e}{ak:22.6e}" for fk, sk, ak in
              zip(f[keep], s[keep], amp[keep], strict=True)]
    return lines


def hist_lines(sig: Signal, bins: int) -> list[str]:
    edges, counts = histogram(sig, bins)
    n = int(counts.sum())
    lines = [f"HISTOGRAM OF {sig.heading}: {bins} equal bins, {n} samples",
             f"  {'FROM':>14}{'TO':>14}{'COUNT':>9}{'PERCENT':>9}"]
    lines += [f"  {lo:14.6g}{hi:14.6g}{c:9d}{100.0 * c / n:9.2f}"
              for lo, hi, c in zip(edges[:-1], edges[1:], counts, strict=True)]
    return lines


def power_lines(sig: Signal, dt: float) -> list[str]:
    p_time, p_psd = absorbed_power(sig, dt)
    return [f"ABSORBED POWER OF {sig.heading}",
            f"  RMS {statistics(sig)['rms']:.6g} {sig.units}",
            f"  ABSORBED POWER = {p_time:.3f} WATTS (time-domain filter; "
            f"{p_psd:.3f} W through the PSD, the 1978 route)"]


# -- the interactive menu ---------------------------------------------------------------

MENU = ("OPTIONS: STOP=-1; NEW SIGNAL=0; STATISTICS=1; PSD=2; TIME PLOT=3; HISTOGRAM=4; "
        "ABSORBED POWER=5; CSV=6")


def _menu_option(text: str) -> int:
    t = text.strip()
    try:
        v = float(t)
    except ValueError:
        v = None
    if v is None or v != int(v) or not -1 <= v <= 6:
        said = f"{t!r} is not a number" if v is None else f"{t} is not one of the options"
        raise Reject(f"{said}: answer -1 (stop), 0 (new signal), 1 (statistics), 2 (PSD), "
                     "3 (time plot), 4 (histogram), 5 (absorbed power) or 6 (CSV)")
    return int(v)


def psd_summary(sig: Signal, dt: float, fmax: float) -> list[str]:
    """The PSD block without its table (what PRINT gets for a PSD plot)."""
    return psd_lines(sig, dt, fmax)[:6]


def hist_summary(sig: Signal, bins: int) -> list[str]:
    """The histogram heading without its table (what PRINT gets for a histogram plot)."""
    return hist_lines(sig, bins)[:1]


def _slug(label: str) -> str:
    return re.sub(r"[^a-z0-9]+", "_", label.lower()).strip("_")[:60] or "signal"


def _ask_signal(a: Asker, rec: RunRecord) -> Signal | None:
    """Ask for a signal; None = STOP."""
    while True:
        try:
            text = a.input("SIGNAL ? ")
        except EOFError:
            raise DialogueEnded("SIGNAL ?") from None
        t = text.strip().lower()
        if t in ("stop", "-1", "quit", "q"):
            return None
        if t in ("?", "help", ""):
            a.out(SIGNAL_HELP)
            continue
        if t == "list":
            for k in range(1, rec.n_items + 1):
                desc, units = rec.item_name(k)
                a.out(f"  ITEM {k:3d}  {desc} ({units})")
            continue
        if t == "other":
            return _ask_other(a, rec)
        try:
            sig = signal(rec, text)
        except InputError as e:
            a.refuse("SIGNAL ? ", text, e.expected)
            continue
        a.accepted("SIGNAL ? ", text)
        return sig


def _ask_other(a: Asker, rec: RunRecord) -> Signal:
    label = a.ask("LABEL ? ", lambda s: s.strip() or _fail("a label please"))
    units = a.ask("UNITS ? ", lambda s: s.strip() or _fail("the units please (e.g. in)"))
    count = a.number(f"NUMBER OF ITEMS (1-{MAX_OTHER_ITEMS}) ? ", "items",
                     lambda v: None if 1 <= v <= MAX_OTHER_ITEMS
                     else f"1 to {MAX_OTHER_ITEMS} items", ints=True)
    terms = []
    for j in range(count):
        k, s = a.numbers(
            f"ITEM NO. & SCALE FACTOR {j + 1} ? ", 2, "item number, scale factor",
            lambda v: None if v[0] == int(v[0]) and 1 <= v[0] <= rec.n_items
            else f"the item number must be 1 to {rec.n_items} (LIST at SIGNAL shows them)")
        terms.append((int(k), s))
    return other_signal(rec, terms, label, units)


def _fail(reason: str):
    raise Reject(reason)


def _ask_file(a: Asker, what: str, default: str, check=None) -> str:
    def parse(s):
        p = s.strip() or default
        folder = Path(p).parent
        if not folder.is_dir():
            raise Reject(f"no folder {folder}")
        if check is not None:
            try:
                check(p)
            except InputError as e:
                raise Reject(str(e)) from None
        return p
    return a.ask(f"{what} [{default}] ? ", parse)


def run_menu(rec: RunRecord, report: PrintReport, input_fn: Callable[[str], str],
             output_fn: Callable[[str], None], *, fmax: float = 25.0,
             check_output: Callable[[str], None] | None = None,
             strict: bool = False) -> None:
    """The interactive BANALYZE session: signal, then options, until STOP.

    Args:
        rec: the run.
        report: the PRINT report the session writes.
        input_fn, output_fn: as for :func:`ridejax.bcret.run_dialogue`.
        fmax: highest frequency of PSD tables and plots, Hz.
        check_output: called with every plot or CSV file name answered; an
            :class:`InputError` it raises (the file is an input, or exists) asks again.
        strict: the first refused answer raises
            :class:`~ridejax.bcret.AnswerRefused` (piped answers: asking again would
            read the next line, meant for the next question).

    Raises:
        DialogueEnded: the input ended (the PRINT file is complete up to then).
    """
    from . import plotting

    a = Asker(input_fn, output_fn, strict=strict)
    for line in rec.identification():
        output_fn(line)
    output_fn(SIGNAL_HELP)
    sig = _ask_signal(a, rec)
    while sig is not None:
        report.section(sig)
        output_fn(f"SIGNAL: {sig.heading} = {sig.definition}")
        listed: set[tuple] = set()  # tables already in PRINT for this signal

        def table_once(key: tuple, lines: list[str], listed: set[tuple] = listed) -> None:
            # Asked twice (a table, then a plot, or the table again), a table goes into
            # PRINT once; the second time PRINT says where it is.
            if key in listed:
                report.add([f"{lines[0]}: the table is listed above"])
            else:
                listed.add(key)
                report.add(lines)

        while True:
            output_fn(MENU)
            opt = a.ask("OPTION ? ", _menu_option, MENU)
            if opt == -1:
                output_fn(f"PRINT FILE: {report.path}")
                return
            if opt == 0:
                break
            slug = _slug(sig.label)
            if opt == 1:
                lines = stats_lines(sig)
                for ln in lines:
                    output_fn(ln)
                report.add(lines)
            elif opt == 2:
                table = a.ask("TABLE=1 OR PLOT=2 ? ", _table_or_plot)
                f, s, df = psd_table(sig, rec.dt)
                if table == 1:
                    # TR 12413: the tabular PSD goes to PRINT only, not to the terminal.
                    table_once(("psd", fmax), psd_lines(sig, rec.dt, fmax))
                    output_fn(f"  PSD table written to {report.path} (df = {df:.4g} Hz, "
                              f"0 to {fmax:g} Hz)")
                else:
                    path = _ask_file(a, "PLOT FILE", f"psd_{slug}.png", check_output)
                    plotting.plot_signal_psd(f, s, df=df, label=sig.label, units=sig.units,
                                             title=rec.title(), path=path, fmax=fmax)
                    report.add([*psd_summary(sig, rec.dt, fmax), f"  PSD PLOT: {path}"])
                    output_fn(f"  PSD plot written to {path} (df = {df:.4g} Hz)")
            elif opt == 3:
                path = _ask_file(a, "PLOT FILE", f"time_{slug}.png", check_output)
                plotting.plot_signal(rec.t, sig.values, label=sig.label, units=sig.units,
                                     title=rec.title(), path=path)
                output_fn(f"  time plot written to {path}")
            elif opt == 4:
                table = a.ask("TABLE=1 OR PLOT=2 ? ", _table_or_plot)
                bins = a.ask("NUMBER OF BINS [20] ? ", _bins)
                lines = hist_lines(sig, bins)
                if table == 1:
                    table_once(("hist", bins), lines)
                    for ln in lines:
                        output_fn(ln)
                else:
                    edges, counts = histogram(sig, bins)
                    path = _ask_file(a, "PLOT FILE", f"hist_{slug}.png", check_output)
                    plotting.plot_signal_histogram(edges, counts, label=sig.label,
                                                   units=sig.units, title=rec.title(),
                                                   path=path)
                    report.add([*hist_summary(sig, bins), f"  HISTOGRAM PLOT: {path}"])
                    output_fn(f"  histogram plot written to {path}")
            elif opt == 5:
                try:
                    lines = power_lines(sig, rec.dt)
                except InputError as e:
                    output_fn(f"  ** refused: {e.expected}")
                    continue
                for ln in lines:
                    output_fn(ln)
                report.add(lines)
            elif opt == 6:
                path = _ask_file(a, "CSV FILE", f"{slug}.csv", check_output)
                write_csv(rec, sig, path)
                output_fn(f"  {sig.heading} written to {path}")
        sig = _ask_signal(a, rec)
    output_fn(f"PRINT FILE: {report.path}")


def _table_or_plot(s: str) -> int:
    t = s.strip().lower()
    if t in ("1", "table", "t"):
        return 1
    if t in ("2", "plot", "p"):
        return 2
    raise Reject("answer 1 (table) or 2 (plot)")


def _bins(s: str) -> int:
    t = s.strip()
    if not t:
        return 20
    try:
        v = int(t)
    except ValueError:
        raise Reject(f"{t!r} is not a whole number of bins") from None
    if not 1 <= v <= 1000:
        raise Reject("1 to 1000 bins")
    return v
