"""A run's record as BANALYZE reads it: the ``.npz`` file of
:func:`ridejax.run.save_record`, checked array by array (:class:`RunRecord`)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from .errors import InputError

__all__ = [
    "RunRecord",
]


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
