"""Design variables: which leaves of a :class:`~ridejax.vehicle.Vehicle` a study varies.

A vehicle is a pytree whose array leaves are its physical numbers (weights, positions,
curve knots, slopes, rates).  A *design space* picks some of their elements as design
variables and leaves the rest fixed.  It is described by a boolean mask pytree (the
vehicle's structure, each array leaf replaced by a NumPy bool array of the same shape)
and gives three views of the same variables:

* a **flat vector** ``p`` (``(n,)``, each element in the classic file's own unit: ft,
  ft/s, lb, lb/ft, lb-s/ft, slug-ft^2), with a name and a unit for every element
  (:attr:`DesignSpace.names`, :attr:`DesignSpace.units`): for printing, for IPOPT, and
  for :func:`jax.grad` of a function of ``p``;
* **equinox partition** (:meth:`DesignSpace.partition`, :meth:`DesignSpace.combine`):
  ``eqx.partition`` of the vehicle into its design leaves and the rest, for code that
  differentiates with :func:`equinox.filter_grad`;
* the **vehicle** itself, rebuilt from a vector by :meth:`DesignSpace.apply` (pure,
  jittable, differentiable in the vector), or by :meth:`DesignSpace.designed` (eager,
  and validated: a design outside the physical range is refused naming the field).

:func:`check_vehicle` is the one validation hook of the design tools (tuning, designed
vehicles): :func:`ridejax.validate.validate_vehicle`, with the vehicle's role
(``"starting vehicle"``, ``"tuned vehicle"``) in the error, so a bad start or a bad
result is named instead of carried on.

Elements are selected per element, not per leaf, so that e.g. a damper's ``(0, 0)``
knot can be held while its other knots move (a damper that pushed at zero rate would
shift the static ride height, and validation refuses it).  By default a space leaves
out what validation pins (:func:`design_mask`'s ``fix_origin``: the damper's and the
tire's value at 0), and :meth:`DesignSpace.limits` gives the range each variable may
take alone under validation's curve rules (knots stay ordered, damper forces resist
the motion, end slopes stay >= 0 where required), within which
:meth:`DesignSpace.typical_change` stays: a typical change of any variable, in the
direction :meth:`DesignSpace.typical_step` gives, is a vehicle that validates (unless
it moves the static state off its curve, which no per-variable range can promise).

Examples:
    >>> import ridejax
    >>> from ridejax.design import DesignSpace
    >>> veh = ridejax.load_vehicle("m151a1")
    >>> space = DesignSpace.of(veh, vary=("damper",), wheels=(0,))
    >>> space.names[:2]
    ('wheel 1 damper rate[1]', 'wheel 1 damper rate[3]')
    >>> space.units[:2]
    ('ft/s', 'ft/s')
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .errors import InputError
from .units import INCH
from .validate import VehicleCheck, validate_vehicle
from .vehicle import Vehicle

__all__ = [
    "CURVE_KINDS",
    "KINDS",
    "Variable",
    "DesignSpace",
    "design_mask",
    "check_vehicle",
]

CURVE_KINDS = ("spring", "damper", "tire_spring", "tire_damper")
"""The curve kinds of a wheel, as :mod:`ridejax.cards` names them."""

KINDS = CURVE_KINDS + ("mass", "wheel_position", "tandem", "sprocket", "hitch", "driver")
"""Everything :func:`design_mask` can vary.

``"mass"`` is the sprung weight, the pitch inertia and the wheel weights (lb,
slug-ft^2); ``"wheel_position"`` the wheels' ``x`` (ft); ``"tandem"`` the beams' inertia,
arm and pivot; ``"sprocket"`` and ``"hitch"`` their three numbers; ``"driver"`` the
driver's station.  The tire (bridging) diameter is never a design variable: tire
bridging is an eager NumPy preprocessing step (:func:`ridejax.integrate.make_road`), so
it has no derivative.
"""

_CURVE_PARTS = ("x", "y", "slope_lo", "slope_hi")

# Unit of each curve part, by whether the curve's abscissa is a deflection or a rate.
_UNITS = {
    "deflection": {"x": "ft", "y": "lb", "slope_lo": "lb/ft", "slope_hi": "lb/ft"},
    "rate": {"x": "ft/s", "y": "lb", "slope_lo": "lb-s/ft", "slope_hi": "lb-s/ft"},
}
_ABSCISSA = {"spring": "deflection", "damper": "rate", "tire_spring": "deflection",
             "tire_damper": "rate"}
_X_WORD = {"deflection": "deflection", "rate": "rate"}

# Scalars outside the curves: path (attribute names) -> (kind, label, unit).
_SCALARS = {
    ("sprung_weight",): ("mass", "sprung weight", "lb"),
    ("pitch_inertia",): ("mass", "pitch inertia", "slug-ft^2"),
    ("driver_x",): ("driver", "driver x", "ft"),
    ("driver_y",): ("driver", "driver y", "ft"),
}
_WHEEL_SCALARS = {"x": ("wheel_position", "x", "ft"), "weight": ("mass", "weight", "lb")}
_TANDEM = {"inertia": "slug-ft^2", "arm": "ft", "pivot_x": "ft"}
_SPROCKET = {"clearance": "ft", "x": "ft", "rate": "lb/ft"}
_HITCH = {"x": "ft", "rate": "lb/ft", "damping": "lb-s/ft"}

TYPICAL_X_CHANGE = {"deflection": 1.0 * INCH, "rate": 1.0 * INCH}
"""The "typical change" of a knot abscissa: 1 in (deflection curves) or 1 in/s (rate
curves), in ft or ft/s.  See :meth:`DesignSpace.typical_change`."""

TYPICAL_FRACTION = 0.1
"""The "typical change" of every other variable, as a fraction of its scale (10 %)."""


def check_vehicle(vehicle: Vehicle, role: str, *, file: str | None = None) -> VehicleCheck:
    """:func:`~ridejax.validate.validate_vehicle`, naming the vehicle's role in the error.

    Args:
        vehicle: a concrete, unbatched vehicle.
        role: what it is to the caller, e.g. ``"starting vehicle"``, ``"tuned vehicle"``.
        file: the file it came from, if any.

    Returns:
        The :class:`~ridejax.validate.VehicleCheck`.

    Raises:
        InputError: as ``validate_vehicle``, with the role where the file goes
            (``"tuned vehicle: field wheel 1 damper: expected ..."``).
    """
    try:
        return validate_vehicle(vehicle, file=file)
    except InputError as e:
        where = role if e.file is None else f"{e.file} ({role})"
        raise InputError(e.expected, file=where, card=e.card, columns=e.columns,
                         field=e.field, value=e.value) from None


@dataclasses.dataclass(frozen=True)
class Variable:
    """One design variable: one element of one array leaf of the vehicle.

    Attributes:
        name: readable name, e.g. ``"wheel 1 damper force[3]"`` (wheels and breakpoints
            1-based, as on the cards).
        unit: the classic file's unit of the value (``"ft"``, ``"ft/s"``, ``"lb"``,
            ``"lb/ft"``, ``"lb-s/ft"``, ``"slug-ft^2"``).
        kind: one of :data:`KINDS`.
        wheel: 0-based wheel index, or None.
        curve: the curve kind (one of :data:`CURVE_KINDS`), or None.
        part: for a curve, ``"x"``, ``"y"``, ``"slope_lo"`` or ``"slope_hi"``; else the
            attribute name.
        index: 0-based element index within the leaf (the breakpoint for ``x``/``y``),
            or None for a scalar leaf.
        leaf: index of the leaf in ``jax.tree_util.tree_leaves(vehicle)``.
    """

    name: str
    unit: str
    kind: str
    wheel: int | None
    curve: str | None
    part: str
    index: int | None
    leaf: int


def _attr_names(path) -> tuple:
    """Key path -> tuple of attribute names and sequence indices."""
    out = []
    for k in path:
        if isinstance(k, jax.tree_util.GetAttrKey):
            out.append(k.name)
        elif isinstance(k, jax.tree_util.SequenceKey):
            out.append(k.idx)
        else:  # pragma: no cover - Vehicle has only attributes and tuples
            out.append(str(k))
    return tuple(out)


def _describe(path: tuple, shape: tuple, vehicle: Vehicle) -> list[dict] | None:
    """Per-element description of one leaf, or None for a leaf that is never a variable."""
    n = int(np.prod(shape)) if shape else 1
    idx = list(range(n)) if shape else [None]
    if path in _SCALARS:
        kind, label, unit = _SCALARS[path]
        return [dict(name=label, unit=unit, kind=kind, wheel=None, curve=None, part=path[0],
                     index=None)]
    if path[0] == "wheels":
        i = path[1]
        rest = path[2:]
        if rest[0] in _WHEEL_SCALARS:
            kind, label, unit = _WHEEL_SCALARS[rest[0]]
            return [dict(name=f"wheel {i + 1} {label}", unit=unit, kind=kind, wheel=i,
                         curve=None, part=rest[0], index=None)]
        curve = rest[0]
        part = rest[-1]
        if curve not in _ABSCISSA or part not in _CURVE_PARTS:
            return None
        axis = _ABSCISSA[curve]
        unit = _UNITS[axis][part]
        label = curve.replace("_", " ")
        words = {"x": _X_WORD[axis], "y": "force", "slope_lo": "initial slope",
                 "slope_hi": "final slope"}
        out = []
        for k in idx:
            suffix = f"[{k + 1}]" if k is not None else ""
            out.append(dict(name=f"wheel {i + 1} {label} {words[part]}{suffix}", unit=unit,
                            kind=curve, wheel=i, curve=curve, part=part, index=k))
        return out
    if path[0] == "tandems":
        return [dict(name=f"tandem {path[1] + 1} {path[2]}", unit=_TANDEM[path[2]],
                     kind="tandem", wheel=None, curve=None, part=path[2], index=None)]
    if path[0] == "sprocket":
        return [dict(name=f"sprocket {path[1]}", unit=_SPROCKET[path[1]], kind="sprocket",
                     wheel=None, curve=None, part=path[1], index=None)]
    if path[0] == "hitch":
        return [dict(name=f"hitch {path[1]}", unit=_HITCH[path[1]], kind="hitch",
                     wheel=None, curve=None, part=path[1], index=None)]
    return None  # tire_diameter: not differentiable (eager bridging)


def _curve_of(vehicle: Vehicle, wheel: int, kind: str):
    w = vehicle.wheels[wheel]
    if kind == "damper":
        return None if w.damper is None else w.damper.curve
    return getattr(w, kind)


def _pinned(c) -> set:
    """The ``(part, index)`` elements of a curve that set its value at 0.

    Validation requires a damper (suspension or tire) to exert no force at zero rate
    and a tire spring none at zero deflection: ``f(0) = 0`` is an equality, so whatever
    sets ``f(0)`` is held.  With a knot at 0, that knot's abscissa and force; with 0
    inside a segment, the two knots that bound it; with 0 outside the knots, the end
    knot and the end slope; for a single line (``x[0]``, ``y[0]``, slope), ``y[0]``
    when ``x[0] = 0`` (else ``y[0]`` and the slope).  Every other element of the curve
    leaves ``f(0)`` alone.
    """
    xs = np.asarray(c.x, float)
    if c.n_segments == 1:
        return {("y", 0)} if xs[0] == 0.0 else {("y", 0), ("slope_lo", None)}
    at = np.flatnonzero(xs == 0.0)
    if at.size:
        k = int(at[0])
        return {("x", k), ("y", k)}
    if 0.0 < xs[0]:
        return {("x", 0), ("y", 0), ("slope_lo", None)}
    if 0.0 > xs[-1]:
        k = xs.size - 1
        return {("x", k), ("y", k), ("slope_hi", None)}
    k = int(np.searchsorted(xs, 0.0)) - 1
    return {("x", k), ("y", k), ("x", k + 1), ("y", k + 1)}


def _element_selected(d: dict, vehicle: Vehicle, vary: set, wheels, parts, fix_origin) -> bool:
    if d["kind"] not in vary:
        return False
    if d["wheel"] is not None and wheels is not None and d["wheel"] not in wheels:
        return False
    if d["curve"] is None:
        return True
    if d["part"] not in parts:
        return False
    c = _curve_of(vehicle, d["wheel"], d["curve"])
    if c.n_segments == 1 and d["part"] not in ("y", "slope_lo"):
        # A single line is (x[0], y[0], slope_lo): moving x[0] duplicates moving y[0],
        # and slope_hi is not used.
        return False
    if d["curve"] in fix_origin and (d["part"], d["index"]) in _pinned(c):
        return False
    return True


def design_mask(
    vehicle: Vehicle,
    vary: Iterable[str] = ("spring", "damper"),
    *,
    wheels: Iterable[int] | None = None,
    parts: Iterable[str] = _CURVE_PARTS,
    fix_origin: Iterable[str] = ("damper", "tire_spring", "tire_damper"),
):
    """A boolean mask pytree selecting design variables of ``vehicle``.

    Args:
        vehicle: the vehicle (concrete leaves).
        vary: kinds of variables, from :data:`KINDS` (``"all"`` selects every kind).
        wheels: 0-based wheel indices whose curves and numbers vary (default all).
        parts: curve parts that vary: ``"x"`` (knot abscissae: deflection, ft, or rate,
            ft/s), ``"y"`` (knot forces, lb), ``"slope_lo"``, ``"slope_hi"`` (the
            initial and final slopes, lb/ft or lb-s/ft).
        fix_origin: curve kinds whose value at 0 is held: a damper (and a tire damper)
            exerts no force at zero rate, a tire none at zero deflection, which
            :func:`~ridejax.validate.validate_vehicle` requires.  The elements that set
            that value are left out (the knot at 0, or the two knots either side of
            it; see :func:`_pinned`), so that every variable of the space can move
            in a vehicle that validates.  Pass ``()`` to free them (derivative checks
            that want every number of the curve do).

    Returns:
        A pytree with the vehicle's structure whose array leaves are NumPy bool arrays
        of the leaf's shape (True = design variable).  Single-segment curves contribute
        only their ``y`` and ``slope_lo`` (a line's other numbers are redundant or
        unused).

    Raises:
        InputError: an unknown kind or part, or a wheel index out of range.
    """
    vary = set(KINDS) if "all" in set(vary) else set(vary)
    bad = vary - set(KINDS)
    if bad:
        raise InputError(f"design kinds from {', '.join(KINDS)} or 'all'", field="vary",
                         value=sorted(bad))
    parts = tuple(parts)
    if set(parts) - set(_CURVE_PARTS):
        raise InputError(f"curve parts from {', '.join(_CURVE_PARTS)}", field="parts",
                         value=parts)
    if wheels is not None:
        wheels = tuple(int(i) for i in wheels)
        for i in wheels:
            if not 0 <= i < vehicle.n_wheels:
                raise InputError(f"wheel indices 0..{vehicle.n_wheels - 1} (0-based)",
                                 field="wheels", value=i)
    fix_origin = tuple(fix_origin)

    def leaf_mask(path, leaf):
        shape = np.shape(leaf)
        desc = _describe(_attr_names(path), shape, vehicle)
        if desc is None:
            return np.zeros(shape, bool)
        flags = [_element_selected(d, vehicle, vary, wheels, parts, fix_origin) for d in desc]
        return np.asarray(flags, bool).reshape(shape)

    return jax.tree_util.tree_map_with_path(leaf_mask, vehicle)


class DesignSpace:
    """The design variables of one vehicle layout, as a flat vector with names and units.

    Built from a vehicle and a mask (:func:`design_mask`); valid for every vehicle with
    the same structure (same wheels, curve sizes and options).  Not a pytree: it is
    static configuration, closed over by jitted functions.

    Attributes:
        variables: one :class:`Variable` per element, in vector order (the vehicle's
            leaf order, then element order).
        size: the number of variables ``n``.
    """

    def __init__(self, vehicle: Vehicle, mask):
        leaves_p = jax.tree_util.tree_flatten_with_path(vehicle)[0]
        m_leaves, m_def = jax.tree_util.tree_flatten(mask)
        v_def = jax.tree_util.tree_structure(vehicle)
        if m_def != v_def:
            raise InputError("a mask with the vehicle's structure (from design_mask)",
                             field="mask")
        self._treedef = v_def
        self._shapes = [np.shape(leaf) for _, leaf in leaves_p]
        self._index: list[np.ndarray] = []
        variables = []
        for j, ((path, leaf), m) in enumerate(zip(leaves_p, m_leaves, strict=True)):
            m = np.asarray(m, bool)
            if m.shape != np.shape(leaf):
                raise InputError(f"mask leaves shaped like the vehicle's ({np.shape(leaf)})",
                                 field=jax.tree_util.keystr(path), value=m.shape)
            flat = np.flatnonzero(m.ravel())
            self._index.append(flat)
            if flat.size == 0:
                continue
            desc = _describe(_attr_names(path), np.shape(leaf), vehicle)
            if desc is None:
                raise InputError("design variables that are differentiable (not the tire "
                                 "diameter)", field=jax.tree_util.keystr(path))
            for k in flat:
                variables.append(Variable(leaf=j, **desc[int(k)]))
        self.variables: tuple[Variable, ...] = tuple(variables)
        self.size = len(variables)
        self._mask = mask

    @classmethod
    def of(cls, vehicle: Vehicle, vary: Iterable[str] = ("spring", "damper"), **kwargs):
        """``DesignSpace(vehicle, design_mask(vehicle, vary, **kwargs))``."""
        return cls(vehicle, design_mask(vehicle, vary, **kwargs))

    # -- views ---------------------------------------------------------------------------

    @property
    def mask(self):
        """The element mask pytree (NumPy bool leaves)."""
        return self._mask

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(v.name for v in self.variables)

    @property
    def units(self) -> tuple[str, ...]:
        return tuple(v.unit for v in self.variables)

    def leaf_mask(self):
        """The mask collapsed to one bool per leaf (an ``eqx.partition`` filter spec)."""
        return jax.tree_util.tree_map(lambda m: bool(np.any(m)), self._mask)

    def partition(self, vehicle: Vehicle):
        """``eqx.partition(vehicle, leaf_mask)``: ``(design leaves, the rest)``.

        Whole leaves are split: a leaf with any design element goes to the first tree.
        Use :meth:`vector` / :meth:`apply` where only some elements of a leaf vary.
        """
        return eqx.partition(vehicle, self.leaf_mask())

    @staticmethod
    def combine(params, static) -> Vehicle:
        """``eqx.combine(params, static)``: the inverse of :meth:`partition`."""
        return eqx.combine(params, static)

    def vector(self, vehicle: Vehicle) -> Float[Array, " n"]:
        """The design variables of ``vehicle`` as a flat ``(n,)`` vector (jittable).

        Works on any vehicle-shaped tree, e.g. a gradient from ``jax.grad``; for the
        design half of :meth:`partition` (or its ``eqx.filter_grad``), :meth:`combine`
        it with the other half first.
        """
        leaves = jax.tree_util.tree_leaves(vehicle)
        if len(leaves) != len(self._index):
            raise InputError("a whole vehicle-shaped tree (combine a partition first)",
                             field="vehicle", value=len(leaves))
        parts = [jnp.ravel(jnp.asarray(leaf))[idx] for leaf, idx in zip(leaves, self._index,
                                                                          strict=True)
                 if idx.size]
        if not parts:
            return jnp.zeros((0,))
        return jnp.concatenate(parts)

    def apply(self, vehicle: Vehicle, p) -> Vehicle:
        """``vehicle`` with its design variables set to ``p`` (``(n,)``; jittable, and
        differentiable in ``p``)."""
        p = jnp.asarray(p)
        if p.shape != (self.size,):
            raise InputError(f"a design vector of shape ({self.size},)", field="p",
                             value=p.shape)
        leaves = jax.tree_util.tree_leaves(vehicle)
        if len(leaves) != len(self._index):
            raise InputError("a vehicle with the design space's structure", field="vehicle")
        out, k = [], 0
        for leaf, idx, shape in zip(leaves, self._index, self._shapes, strict=True):
            if idx.size == 0:
                out.append(leaf)
                continue
            flat = jnp.ravel(jnp.asarray(leaf, dtype=p.dtype)).at[idx].set(p[k:k + idx.size])
            out.append(flat.reshape(shape))
            k += idx.size
        return jax.tree_util.tree_unflatten(self._treedef, out)

    def designed(self, vehicle: Vehicle, p, *, role: str = "designed vehicle") -> Vehicle:
        """:meth:`apply`, eager and validated: the design ``p`` as a vehicle to use.

        Args:
            vehicle: the vehicle the fixed leaves come from.
            p: ``(n,)`` design vector, the space's units (concrete).
            role: the vehicle's name in an error message.

        Raises:
            InputError: ``p`` not finite (field: the first such variable's name), or
                the designed vehicle fails :func:`check_vehicle` (the field it names).
        """
        p = np.asarray(p, float)
        if p.shape == (self.size,) and not np.all(np.isfinite(p)):
            j = int(np.flatnonzero(~np.isfinite(p))[0])
            raise InputError("a finite design value", file=role, field=self.names[j],
                             value=float(p[j]))
        out = self.apply(vehicle, jnp.asarray(p))
        check_vehicle(out, role)
        return out

    # -- scales ----------------------------------------------------------------------------

    def typical_change(self, vehicle: Vehicle) -> np.ndarray:
        """A typical change of each variable, ``(n,)`` in its own unit (eager).

        The rule (used to rank sensitivities and to scale the optimizer's steps):

        * a knot abscissa: 1 in for a deflection curve, 1 in/s for a rate curve, or
          half the distance to the nearest neighbouring knot if that is less (so that
          the knots stay ordered after a typical change either way);
        * a knot force: 10 % of the curve's largest ``|force|`` at its knots;
        * an initial or final slope: 10 % of the curve's largest ``|segment slope|``;
        * any other number: 10 % of its value, or 1 in if it is a zero position.

        A change of the value by 10 % is meaningless for numbers that are zero (the
        damper's knot at zero rate, a flat final slope), hence the curve-wide scales.
        Where :meth:`limits` leave less room than that on both sides, half the range.
        """
        out = np.empty(self.size)
        p = np.asarray(self.vector(vehicle), float)
        lo, hi = self.limits(vehicle)
        for j, v in enumerate(self.variables):
            if v.curve is not None:
                c = _curve_of(vehicle, v.wheel, v.curve)
                axis = _ABSCISSA[v.curve]
                if v.part == "x":
                    out[j] = TYPICAL_X_CHANGE[axis]
                elif v.part == "y":
                    out[j] = TYPICAL_FRACTION * float(np.max(np.abs(np.asarray(c.y))))
                else:
                    out[j] = TYPICAL_FRACTION * float(
                        np.max(np.abs(np.asarray(c.segment_slopes))))
            else:
                out[j] = TYPICAL_FRACTION * abs(float(p[j]))
            if not out[j] > 0:
                out[j] = INCH if v.unit == "ft" else 1.0
            room = max(hi[j] - p[j], p[j] - lo[j])
            if v.part == "x" and v.curve is not None:
                room = min(hi[j] - p[j], p[j] - lo[j])  # both ways: stay ordered
            if out[j] >= room:
                out[j] = 0.5 * room
        return out

    def limits(self, vehicle: Vehicle) -> tuple[np.ndarray, np.ndarray]:
        """The range each variable may take alone (the others as in ``vehicle``) under
        :func:`~ridejax.validate.validate_vehicle`'s rules on curves and numbers (eager).

        * a knot abscissa: strictly between its neighbours (knots stay increasing);
        * a knot force of a damper (suspension or tire): the sign of its rate, so the
          force resists the motion (>= 0 at a positive rate, <= 0 at a negative one;
          a one-way damper's rebound knots are free); of a tire spring: >= 0 at a
          positive deflection;
        * a final slope of any curve, and a two-way damper's initial slope: >= 0;
        * a weight or an inertia: > 0; a wheel position: between its neighbours, the
          front wheel ahead of the CG, the rear one behind it.

        The static state (a rising spring at the static deflection, a stable
        equilibrium) is not a per-variable range: a design that moves it off its curve
        is refused by validation all the same.

        Returns:
            ``(lo, hi)``, ``(n,)`` each, the space's units (``-inf``/``inf`` for none).
            A knot must stay strictly inside; the other bounds may be reached.
        """
        lo = np.full(self.size, -np.inf)
        hi = np.full(self.size, np.inf)
        xw = np.asarray(vehicle.wheel_x, float)
        for j, v in enumerate(self.variables):
            if v.curve is not None:
                c = _curve_of(vehicle, v.wheel, v.curve)
                xs = np.asarray(c.x, float)
                damper = v.curve in ("damper", "tire_damper")
                one_way = (v.curve == "damper"
                           and not vehicle.wheels[v.wheel].damper.two_way)
                if v.part == "x":
                    if v.index > 0:
                        lo[j] = xs[v.index - 1]
                    if v.index < xs.size - 1:
                        hi[j] = xs[v.index + 1]
                elif v.part == "y":
                    r = xs[v.index]
                    if (damper or v.curve == "tire_spring") and r > 0:
                        lo[j] = 0.0
                    elif damper and r < 0 and not one_way:
                        hi[j] = 0.0
                elif v.part == "slope_hi" or (v.part == "slope_lo" and damper
                                              and not one_way):
                    lo[j] = 0.0
            elif v.part in ("weight", "sprung_weight", "pitch_inertia", "inertia"):
                lo[j] = 0.0
            elif v.kind == "wheel_position":
                i = v.wheel
                hi[j] = xw[i - 1] if i > 0 else np.inf
                lo[j] = xw[i + 1] if i < xw.size - 1 else -np.inf
                if i == 0:
                    lo[j] = max(lo[j], 0.0)
                if i == xw.size - 1:
                    hi[j] = min(hi[j], 0.0)
        return lo, hi

    def typical_step(self, vehicle: Vehicle) -> np.ndarray:
        """A typical change of each variable with a sign that stays inside
        :meth:`limits`: ``+typical_change`` where that is allowed, else minus it
        (``(n,)``, eager).  E.g. a damper's final slope of 0 can only grow."""
        p = np.asarray(self.vector(vehicle), float)
        typ = self.typical_change(vehicle)
        lo, hi = self.limits(vehicle)
        return np.where(p + typ <= hi, typ, -typ)

    def directions(self, vehicle: Vehicle) -> tuple[str, ...]:
        """Per variable, the ways a typical change can go inside :meth:`limits`:
        ``"both"``, ``"increase"`` or ``"decrease"`` (a variable on a bound: its
        derivative is one-sided for a real design)."""
        p = np.asarray(self.vector(vehicle), float)
        typ = self.typical_change(vehicle)
        lo, hi = self.limits(vehicle)
        out = []
        for up, down in zip(p + typ <= hi, p - typ >= lo, strict=True):
            out.append("both" if up and down else "increase" if up else "decrease")
        return tuple(out)

    # -- curve structure, for bounds -------------------------------------------------------

    def chains(self, vehicle: Vehicle, what: str) -> list[list]:
        """Per curve with a design variable in it, the ordered knot entries of ``what``.

        Args:
            vehicle: the vehicle (concrete).
            what: ``"x"`` (knot abscissae) or ``"y"`` (knot forces).

        Returns:
            A list of ``(curve kind, wheel, entries)``, ``entries`` one per knot, left to
            right: the variable's vector index (int) or, for a fixed knot, its value
            (float, wrapped in a 1-tuple).
        """
        where: dict[tuple, int] = {}
        for j, v in enumerate(self.variables):
            if v.curve is not None and v.part == what:
                where[(v.wheel, v.curve, v.index)] = j
        seen = sorted({(w, c) for (w, c, _) in where})
        out = []
        for w, c in seen:
            curve = _curve_of(vehicle, w, c)
            vals = np.asarray(getattr(curve, what), float)
            entries = [where.get((w, c, k), (float(vals[k]),)) for k in range(vals.size)]
            out.append((c, w, entries))
        return out

    def __repr__(self) -> str:
        return f"DesignSpace({self.size} variables: {', '.join(self.names[:4])}" + (
            ", ...)" if self.size > 4 else ")")

