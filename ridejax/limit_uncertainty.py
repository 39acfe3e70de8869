"""A ride-limiting speed with its uncertainty: many random courses per roughness level.

A measured course is one realization of a roughness level: two courses of the same RMS
roughness ride differently (over 200 courses of 401 ft at 4 in RMS, the Appendix I jeep's
6 W speed runs from 15 to 35 mph, standard deviation 4.1 mph: the README's study).
:func:`limit_speed_by_roughness` makes ``N`` seeded random courses per RMS level
(:func:`ridejax.roughness.random_profile`), finds every course's 6 W speed in one
batched, compiled computation (:func:`ridejax.speed_limit.speed_limit_surface`,
refinement included), and gives per level the mean limiting speed and an interval for it.

**The interval** (default ``method="t"``) is the Student t confidence interval of the
level's *mean* limiting speed, the mean over every course a level's spectrum could
produce: ``mean +/- t_{(1+c)/2, n-1} s / sqrt(n)``, ``s`` the sample standard deviation
(``n - 1`` in its denominator), ``c`` the confidence (0.90), the quantile of Student's t
with ``n - 1`` degrees of freedom (:func:`student_t_quantile`).  It is not a range for one
course's speed: that is the spread of the dots (``std_mph``, the minimum and maximum).
``method="bootstrap"``: the percentile bootstrap of the mean (``resamples`` resamples of
the ``n`` speeds with replacement, the ``(1-c)/2`` and ``(1+c)/2`` quantiles of their
means), seeded from ``seed``.  How often each covers the mean is measured by
``studies/limit_interval_coverage.py`` (README).

**Seeds.**  Course ``r`` (0-based) of level ``rms_in`` uses the seed (:func:`course_seed`)

    SeedSequence(seed, spawn_key=(round(rms_in * 1e6), r)).generate_state(1, uint64)[0] >> 11

(``numpy.random``; a 53-bit integer, exact in any JSON reader), passed to
:func:`~ridejax.roughness.random_profile`.  So a run is reproducible from ``seed``; a
level's courses do not depend on which other levels or how many realizations were asked
(the first 10 of 200 are the 10); two levels that round to the same 1e-6 in are refused,
and every course of a run has its own seed (checked), so two levels never share a course
(``random_profile`` with one seed at two RMS levels would give one shape, scaled).  The
bootstrap's resamples draw from one ``default_rng(SeedSequence(seed, spawn_key=(0,)))``
for the run, the levels with a mean in order.

**A course with no speed.**  A course that stays below the limit up to the highest
speed of the grid ("not reached"), reaches it below the lowest, or has a diverged run
below its crossing ("not determined") has no limiting speed.  Such a course is never
dropped from a level: dropping the smoothest courses would bias the mean low.  A level
with one or more of them has no mean and no interval (NaN; ``None`` in the JSON), its
counts say why, and, when every missing course is "not reached", ``mean_at_least_mph``
is the mean with those courses at the highest grid speed, a lower bound on the mean of
the ``n`` speeds.  Widen the speeds and run again.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from . import speed_limit
from .dynamics import EXACT, Smoothing
from .errors import InputError
from .roughness import random_name, random_profile
from .sweep import DEFAULT_MEMORY_MB
from .terrain import Terrain
from .vehicle import Vehicle

__all__ = [
    "CONFIDENCE",
    "METHODS",
    "student_t_quantile",
    "mean_interval",
    "interval_coverage",
    "course_seed",
    "random_courses",
    "RoughnessLimits",
    "limit_speed_by_roughness",
]

CONFIDENCE = 0.90
"""Default confidence of the interval (the issue's 90 %)."""

METHODS = ("t", "bootstrap")
"""Interval methods: Student t (default) and the percentile bootstrap of the mean."""

_BOOTSTRAP_KEY = (0,)
_SEED_BITS = 53
_BISECTIONS = 80
"""Halvings of (0, 1) for the t quantile: ``y`` to 2**-80 = 8e-25 (absolute)."""
_PAD = 64
"""The t quantile evaluates in blocks of this many (one compile for every small call)."""


# -- the Student t quantile ---------------------------------------------------------------


def student_t_quantile(prob, dof) -> np.ndarray:
    """The ``prob`` quantile of Student's t distribution with ``dof`` degrees of freedom.

    Numpy and JAX have no t quantile (and scipy is not a dependency), so it is the
    inverse of the regularized incomplete beta function: for ``p > 1/2``,
    ``t = sqrt(dof y / (1 - y))`` with ``y`` the root of ``I_y(1/2, dof/2) = 2p - 1``
    (``jax.scipy.special.betainc``), found by bisection on ``y`` in ``(0, 1)`` to the
    float64 resolution; the lower tail by symmetry; ``dof = inf``: the normal quantile
    (``jax.scipy.special.ndtri``).

    Args:
        prob: probabilities in (0, 1), any shape.
        dof: degrees of freedom, > 0 (not necessarily whole; ``inf`` allowed), broadcast
            against ``prob``.

    Returns:
        float64 array of the broadcast shape: ``t`` with ``P(T <= t) = prob``.

    Raises:
        InputError: a probability outside (0, 1) or a non-positive number of degrees of
            freedom.

    Examples:
        >>> round(float(student_t_quantile(0.95, 9)), 3)
        1.833
    """
    import jax.numpy as jnp
    from jax.scipy.special import betainc, ndtri

    p = np.asarray(prob, float)
    nu = np.asarray(dof, float)
    if not np.all((p > 0) & (p < 1)):
        raise InputError("probabilities strictly between 0 and 1", field="prob",
                         value=p.tolist())
    if not np.all(nu > 0):  # NaN fails too
        raise InputError("degrees of freedom > 0", field="dof", value=nu.tolist())
    p, nu = np.broadcast_arrays(p, nu)
    shape = p.shape
    # Flat, padded to a multiple of _PAD: one compiled betainc serves every small call.
    k = p.size
    size = -(-max(k, 1) // _PAD) * _PAD
    p = np.concatenate([p.ravel(), np.full(size - k, 0.75)])
    nu = np.concatenate([nu.ravel(), np.ones(size - k)])
    upper = np.where(p >= 0.5, p, 1.0 - p)
    target = 2.0 * upper - 1.0  # I_y(1/2, nu/2) for the upper-tail t
    finite = np.isfinite(nu)
    half_nu = jnp.asarray(0.5 * np.where(finite, nu, 1.0))
    lo, hi = np.zeros(size), np.ones(size)
    for _ in range(_BISECTIONS):
        mid = 0.5 * (lo + hi)
        below = np.asarray(betainc(0.5, half_nu, jnp.asarray(mid))) < target
        lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
    y = 0.5 * (lo + hi)
    with np.errstate(divide="ignore"):
        t = np.sqrt(np.where(finite, nu, 1.0) * y / (1.0 - y))
    t = np.where(finite, t, np.asarray(ndtri(jnp.asarray(upper))))
    t = np.where(target == 0.0, 0.0, t)
    return np.where(p >= 0.5, t, -t)[:k].reshape(shape)


# -- the interval of the mean -------------------------------------------------------------


def _check_confidence(confidence) -> float:
    try:
        c = float(confidence)
    except (TypeError, ValueError):
        raise InputError("a confidence between 0 and 1, e.g. 0.9", field="confidence",
                         value=confidence) from None
    if not (0.0 < c < 1.0):
        raise InputError("a confidence between 0 and 1, e.g. 0.9", field="confidence",
                         value=confidence)
    return c


def _check_method(method) -> str:
    if method not in METHODS:
        raise InputError(f"an interval method, one of {', '.join(METHODS)}", field="method",
                         value=method)
    return method


def mean_interval(speeds_mph, *, confidence: float = CONFIDENCE, method: str = "t",
                  resamples: int = 10_000, rng: np.random.Generator | None = None):
    """The mean of ``speeds_mph`` along the last axis and its confidence interval.

    Args:
        speeds_mph: ``(..., n)`` limiting speeds, mph, ``n >= 2``, all finite (one row
            per level, one column per course).
        confidence: the interval's confidence (default 0.90).
        method: ``"t"``: ``mean +/- t_{(1+c)/2, n-1} s / sqrt(n)`` (``s`` with ``n - 1``
            in its denominator); ``"bootstrap"``: the ``(1-c)/2`` and ``(1+c)/2``
            quantiles (numpy's default, linear) of the means of ``resamples``
            resamples with replacement of each row.
        resamples: bootstrap resamples per row.
        rng: the bootstrap's generator (default ``numpy.random.default_rng(0)``).

    Returns:
        ``(mean_mph, low_mph, high_mph)``, float64 arrays of shape ``(...)``.

    Raises:
        InputError: fewer than two speeds, a non-finite speed, a bad confidence or method.
    """
    v = np.asarray(speeds_mph, float)
    c = _check_confidence(confidence)
    _check_method(method)
    if v.ndim == 0 or v.shape[-1] < 2:
        raise InputError("at least two speeds per row (mph)", field="speeds_mph",
                         value=v.tolist())
    if not np.all(np.isfinite(v)):
        raise InputError("finite speeds (mph): a course with no limiting speed has no place "
                         "in a mean", field="speeds_mph", value=v.tolist())
    n = v.shape[-1]
    mean = v.mean(axis=-1)
    if method == "t":
        half = student_t_quantile(0.5 + 0.5 * c, n - 1) * v.std(axis=-1, ddof=1) / math.sqrt(n)
        return mean, mean - half, mean + half
    if int(resamples) != resamples or resamples < 1:
        raise InputError("a whole number of resamples >= 1", field="resamples", value=resamples)
    rng = np.random.default_rng(0) if rng is None else rng
    flat = v.reshape(-1, n)
    low, high = np.empty(flat.shape[0]), np.empty(flat.shape[0])
    for i, row in enumerate(flat):
        means = row[rng.integers(0, n, size=(int(resamples), n))].mean(axis=1)
        low[i], high[i] = np.quantile(means, [0.5 - 0.5 * c, 0.5 + 0.5 * c])
    return mean, low.reshape(mean.shape), high.reshape(mean.shape)


def interval_coverage(population_mph, n: int, *, draws: int = 2000,
                      confidence: float = CONFIDENCE, method: str = "t",
                      replace: bool = True, resamples: int = 2000,
                      rng: np.random.Generator | None = None) -> dict:
    """How often the interval from ``n`` courses covers the mean of a population of courses.

    The check of the interval procedure given the courses: the population's mean is the
    "truth"; ``draws`` times, ``n`` of its speeds are drawn and :func:`mean_interval`
    computed from them; the result is the fraction of intervals that hold the truth.
    ``replace=True`` draws with replacement, i.i.d. from the population's empirical
    distribution, whose mean is the truth exactly (so the nominal confidence is what a
    correct procedure gives, up to the distribution's shape); ``replace=False`` draws
    ``n`` distinct courses, for which any interval that ignores the finite population is
    conservative (the mean's spread is smaller by ``sqrt((M - n) / (M - 1))``).

    Args:
        population_mph: ``(M,)`` limiting speeds of ``M`` courses of one level, mph.
        n: courses per drawn sample (>= 2; ``<= M`` without replacement).
        draws: samples drawn.
        confidence, method, resamples: as :func:`mean_interval`.
        replace: draw with replacement (default) or without.
        rng: the generator (default ``numpy.random.default_rng(0)``).

    Returns:
        ``{"truth_mph", "covered", "stderr", "draws", "n", "mean_width_mph", "replace",
        "method", "confidence"}``: ``covered`` the fraction, ``stderr`` its binomial
        standard error ``sqrt(f (1 - f) / draws)``, ``mean_width_mph`` the mean width of
        the intervals.
    """
    pop = np.asarray(population_mph, float).ravel()
    n = _check_realizations(n, "n")
    if not replace and n > pop.size:
        raise InputError(f"at most the population's {pop.size} courses without replacement",
                         field="n", value=n)
    rng = np.random.default_rng(0) if rng is None else rng
    if replace:
        idx = rng.integers(0, pop.size, size=(int(draws), n))
    else:
        idx = np.argsort(rng.random((int(draws), pop.size)), axis=1)[:, :n]
    truth = float(pop.mean())
    _, low, high = mean_interval(pop[idx], confidence=confidence, method=method,
                                 resamples=resamples, rng=rng)
    f = float(np.mean((low <= truth) & (truth <= high)))
    return {"truth_mph": truth, "covered": f, "stderr": math.sqrt(f * (1 - f) / int(draws)),
            "draws": int(draws), "n": n, "mean_width_mph": float(np.mean(high - low)),
            "replace": bool(replace), "method": method, "confidence": float(confidence)}


# -- the courses ------------------------------------------------------------------------------


def check_seed(seed, field: str = "seed") -> int:
    """A non-negative whole number (an int, or text of one); else InputError."""
    if isinstance(seed, bool):
        raise InputError("a whole number >= 0", field=field, value=seed)
    if isinstance(seed, (int, np.integer)):
        s = int(seed)
    else:
        try:
            s = int(str(seed).strip())
        except ValueError:
            raise InputError("a whole number >= 0", field=field, value=seed) from None
    if s < 0:
        raise InputError("a whole number >= 0", field=field, value=seed)
    return s


def _check_realizations(n, field: str = "realizations") -> int:
    try:
        ok = not isinstance(n, bool) and float(n) == int(n) and int(n) >= 2
    except (TypeError, ValueError, OverflowError):
        ok = False
    if not ok:
        raise InputError("a whole number of courses per level >= 2 (an interval needs two)",
                         field=field, value=n)
    return int(n)


def check_levels(rms_in, field: str = "rms_in") -> np.ndarray:
    """``(L,)`` RMS levels, in: finite, > 0, distinct to 1e-6 in; else InputError."""
    try:
        r = np.atleast_1d(np.asarray(rms_in, float))
    except (TypeError, ValueError):
        raise InputError("RMS roughness levels, inches", field=field, value=rms_in) from None
    if r.ndim != 1 or r.size == 0 or not np.all(np.isfinite(r) & (r > 0)):
        raise InputError("one or more finite RMS roughness levels > 0 (inches)", field=field,
                         value=r.tolist())
    keys = [_level_key(x) for x in r]
    if len(set(keys)) != len(keys):
        raise InputError("distinct RMS levels (to 1e-6 in)", field=field, value=r.tolist())
    return r


def _level_key(rms_in: float) -> int:
    return round(float(rms_in) * 1e6)


def course_seed(seed: int, rms_in: float, realization: int) -> int:
    """The seed of course ``realization`` (0-based) of level ``rms_in`` in a run of ``seed``.

    ``SeedSequence(seed, spawn_key=(round(rms_in * 1e6), realization))``'s first 64-bit
    word, shifted right 11 bits (a 53-bit integer); see the module notes.
    """
    s = check_seed(seed)
    ss = np.random.SeedSequence(s, spawn_key=(_level_key(rms_in), int(realization)))
    return int(ss.generate_state(1, np.uint64)[0]) >> (64 - _SEED_BITS)


def random_courses(rms_in, realizations: int, seed: int, *, n_points: int = 401,
                   spacing_ft: float = 1.0) -> list[Terrain]:
    """The ``L x N`` seeded random courses of a run, level-major (row ``i N + r``).

    Course ``r`` of level ``i`` is ``random_profile(rms_in[i], seed=course_seed(seed,
    rms_in[i], r), n_points=n_points, spacing_ft=spacing_ft)``, named like
    ``RAND200-007`` (level ``2.00`` in, 7th course; ``RMS2.001-007`` when two levels
    round to one hundredth) and labelled with its level, number
    and run seed.

    Args:
        rms_in: ``(L,)`` RMS roughness levels, in (distinct, > 0).
        realizations: courses per level ``N`` (>= 2).
        seed: the run's seed (a whole number >= 0).
        n_points, spacing_ft: each course's points and spacing, ft (the shipped random
            terrains: 401 points at 1 ft).

    Returns:
        ``L * N`` :class:`~ridejax.terrain.Terrain`.
    """
    levels = check_levels(rms_in)
    n = _check_realizations(realizations)
    s = check_seed(seed)
    seeds = [course_seed(s, x, r) for x in levels for r in range(n)]
    if len(set(seeds)) != len(seeds):  # 53-bit hashes of distinct keys: ~1e-11 for 600
        raise InputError("a seed whose courses all differ (two coincided; try another)",
                         field="seed", value=seed)
    prefix = [random_name(float(x)) for x in levels]
    if len(set(prefix)) != len(prefix):  # levels closer than 0.01 in: name them in full
        prefix = [f"RMS{x:g}" for x in levels]
    out = []
    for i, x in enumerate(levels):
        for r in range(n):
            out.append(random_profile(
                float(x), seed=seeds[i * n + r], n_points=n_points, spacing_ft=spacing_ft,
                name=f"{prefix[i]}-{r + 1:03d}",
                label=f"RANDOM {x:.2f} IN RMS COURSE {r + 1} OF {n} RUN SEED {s}"))
    return out


# -- the result -----------------------------------------------------------------------------


def _frozen(a) -> np.ndarray:
    a = np.array(a)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class RoughnessLimits:
    """The limiting speed per roughness level: every course's, the mean and its interval.

    Arrays are read-only.  ``L`` levels, ``N`` courses per level.

    Attributes:
        vehicle_name: the vehicle's identification.
        rms_in: ``(L,)`` the RMS roughness levels, in.
        seed: the run's seed; course_seeds: ``(L, N)`` each course's seed
            (:func:`course_seed`).
        status: ``L`` tuples of ``N`` statuses (:data:`~ridejax.speed_limit.REACHED`,
            ``NOT_REACHED``, ``BELOW_LOWEST``, ``UNDETERMINED``).
        speeds_mph: ``(L, N)`` each course's limiting speed, mph (NaN where it has none).
        mean_mph, low_mph, high_mph: ``(L,)`` the mean speed and its interval, mph (NaN for
            a level with a course that has no speed).
        std_mph: ``(L,)`` sample standard deviation of one course's speed (``n - 1``), mph.
        mean_at_least_mph: ``(L,)`` where every missing course is "not reached", the mean
            with those at the highest grid speed (a lower bound); else NaN.
        confidence: the interval's confidence; method: ``"t"`` or ``"bootstrap"``;
            resamples: the bootstrap's resamples (0 for ``"t"``).
        limit_w: the absorbed-power limit, W.
        n_points, spacing_ft: each course's points and spacing, ft.
        surface: the :class:`~ridejax.speed_limit.LimitSurface` of the ``L * N`` courses
            (rows level-major: course ``r`` of level ``i`` is row ``i N + r``).
    """

    vehicle_name: str
    rms_in: np.ndarray
    seed: int
    course_seeds: np.ndarray
    status: tuple
    speeds_mph: np.ndarray
    mean_mph: np.ndarray
    low_mph: np.ndarray
    high_mph: np.ndarray
    std_mph: np.ndarray
    mean_at_least_mph: np.ndarray
    confidence: float
    method: str
    resamples: int
    limit_w: float
    n_points: int
    spacing_ft: float
    surface: speed_limit.LimitSurface

    @property
    def realizations(self) -> int:
        """Courses per level, ``N``."""
        return int(self.speeds_mph.shape[1])

    @property
    def grid_speeds_mph(self) -> np.ndarray:
        """The speeds of the grid, mph."""
        return self.surface.grid.speeds_mph

    def counts(self, i: int) -> dict:
        """Level ``i``'s courses by outcome: ``reached``, ``not_reached``,
        ``below_lowest``, ``not_determined``."""
        st = self.status[i]
        return {"reached": st.count(speed_limit.REACHED),
                "not_reached": st.count(speed_limit.NOT_REACHED),
                "below_lowest": st.count(speed_limit.BELOW_LOWEST),
                "not_determined": st.count(speed_limit.UNDETERMINED)}

    def method_description(self) -> str:
        """The interval in words, e.g. ``"Student t, 90 %, n-1 = 9 dof"``."""
        pc = f"{100 * self.confidence:g} %"
        if self.method == "t":
            return f"Student t, {pc}, n-1 = {self.realizations - 1} dof"
        return f"percentile bootstrap, {pc}, {self.resamples} resamples"

    def _missing(self, i: int) -> str:
        """Why level ``i`` has no mean: its courses without a speed, counted."""
        c, n = self.counts(i), self.realizations
        v = self.grid_speeds_mph
        parts = []
        if c["not_reached"]:
            parts.append(f"{c['not_reached']} not reached by {v.max():g} MPH")
        if c["below_lowest"]:
            parts.append(f"{c['below_lowest']} reached below {v.min():g} MPH")
        if c["not_determined"]:
            parts.append(f"{c['not_determined']} not determined (a diverged run)")
        return f"{', '.join(parts)} (of {n})"

    def table(self) -> str:
        """The levels as a text table: reached count, mean, interval, spread per level."""
        n = self.realizations
        lines = [
            f"{self.limit_w:g} W SPEED PER ROUGHNESS LEVEL: {n} RANDOM COURSES EACH "
            f"(RUN SEED {self.seed}, {self.n_points} POINTS AT {self.spacing_ft:g} FT)",
            f"INTERVAL: {self.method_description()}, of the level's mean speed "
            "(not of one course's)",
            "",
            "   RMS    REACHED     MEAN    INTERVAL (MPH)       SD   ONE COURSE (MPH)",
            "   (IN)              (MPH)                      (MPH)     MIN -    MAX",
        ]
        for i, x in enumerate(self.rms_in):
            c = self.counts(i)
            head = f"{x:7.2f}   {c['reached']:4d}/{n:<4d}"
            got = self.speeds_mph[i][np.isfinite(self.speeds_mph[i])]
            if math.isfinite(self.mean_mph[i]):
                lines.append(f"{head} {self.mean_mph[i]:7.2f}  {self.low_mph[i]:7.2f} - "
                             f"{self.high_mph[i]:7.2f}  {self.std_mph[i]:7.2f}  "
                             f"{got.min():7.2f} - {got.max():6.2f}")
                continue
            bound = (f"mean >= {self.mean_at_least_mph[i]:.2f} MPH; "
                     if math.isfinite(self.mean_at_least_mph[i]) else "")
            lines.append(f"{head}    no mean or interval: {bound}{self._missing(i)}")
        if not np.all(np.isfinite(self.mean_mph)):
            lines.append("  (a level with a course that has no limiting speed has no mean: "
                         "leaving the course out\n   would bias the mean; widen the speeds)")
        return "\n".join(lines)

    def to_json(self, *, grid: bool = True) -> dict:
        """Levels, every course's seed and speed, the method; with ``grid``, the surface's
        :meth:`~ridejax.speed_limit.LimitSurface.to_json` (every grid value).  Units in
        the keys; NaN as None."""
        num = speed_limit.json_float
        levels = []
        for i, x in enumerate(self.rms_in):
            first = i * self.realizations
            courses = [{"name": self.surface.grid.names[first + r],
                        "seed": int(self.course_seeds[i, r]),
                        "limit_status": self.status[i][r],
                        "limit_speed_mph": num(self.speeds_mph[i, r])}
                       for r in range(self.realizations)]
            levels.append({
                "rms_in": float(x),
                "realizations": self.realizations,
                **self.counts(i),
                "mean_speed_mph": num(self.mean_mph[i]),
                "interval_low_mph": num(self.low_mph[i]),
                "interval_high_mph": num(self.high_mph[i]),
                "std_speed_mph": num(self.std_mph[i]),
                "mean_at_least_mph": num(self.mean_at_least_mph[i]),
                "note": (None if math.isfinite(self.mean_mph[i])
                         else "no mean or interval: " + self._missing(i)),
                "courses": courses,
            })
        out = {
            "vehicle": self.vehicle_name,
            "metric": "absorbed_power_w",
            "limit_w": self.limit_w,
            "confidence": self.confidence,
            "method": self.method,
            "method_description": self.method_description(),
            "interval_of": "the level's mean limiting speed",
            "resamples": self.resamples,
            "seed": self.seed,
            "seed_rule": "course r of level rms_in: SeedSequence(seed, spawn_key=("
                         "round(rms_in * 1e6), r)).generate_state(1, uint64)[0] >> 11",
            "realizations": self.realizations,
            "course_points": self.n_points,
            "course_spacing_ft": self.spacing_ft,
            "speeds_mph": [float(v) for v in self.grid_speeds_mph],
            "levels": levels,
        }
        if grid:
            out["surface"] = self.surface.to_json()
        return out

    def plot(self, ax=None):
        """:func:`ridejax.plotting.plot_limit_by_roughness` of this result."""
        from .plotting import plot_limit_by_roughness

        return plot_limit_by_roughness(self, ax=ax)


def _summarize(status, speeds, grid_max, *, confidence, method, resamples, rng):
    """``(mean, low, high, std, at_least)`` per level from ``(L, N)`` statuses and speeds."""
    n_lev = len(status)
    mean, low, high, std, least = (np.full(n_lev, np.nan) for _ in range(5))
    for i in range(n_lev):
        ok = np.array([s == speed_limit.REACHED for s in status[i]])
        if ok.all():
            m, lo, hi = mean_interval(speeds[i], confidence=confidence, method=method,
                                      resamples=resamples, rng=rng)
            mean[i], low[i], high[i] = float(m), float(lo), float(hi)
            std[i] = float(np.std(speeds[i], ddof=1))
        elif all(s in (speed_limit.REACHED, speed_limit.NOT_REACHED) for s in status[i]):
            least[i] = float(np.where(ok, speeds[i], grid_max).mean())
    return mean, low, high, std, least


def limit_speed_by_roughness(
    vehicle: Vehicle,
    rms_in: Sequence[float],
    speeds_mph,
    *,
    realizations: int,
    seed: int,
    limit_w: float = speed_limit.POWER_LIMIT_W,
    confidence: float = CONFIDENCE,
    method: str = "t",
    resamples: int = 10_000,
    n_points: int = 401,
    spacing_ft: float = 1.0,
    refine: bool = True,
    xtol_mph: float = 1e-3,
    dt: float | None = None,
    smoothing: Smoothing = EXACT,
    chunk_size: int | None = None,
    memory_mb: float = DEFAULT_MEMORY_MB,
    progress=False,
    devices=None,
    validate: bool = True,
    journal=None,
) -> RoughnessLimits:
    """The ``limit_w`` speed over ``realizations`` random courses per RMS level.

    Builds the courses (:func:`random_courses`; seeds as in the module notes), runs them
    all in one :func:`~ridejax.speed_limit.speed_limit_surface` call (one compiled,
    batched grid and its refinement), and summarizes each level (:func:`mean_interval`;
    a level with a course that has no speed gets no mean: module notes).

    Args:
        vehicle: the vehicle.
        rms_in: ``(L,)`` RMS roughness levels, in (detrended; distinct, > 0).
        speeds_mph: ``(S,)`` increasing grid speeds, mph.
        realizations: courses per level ``N`` (>= 2).
        seed: the run's seed, a whole number >= 0.
        limit_w: the absorbed-power limit, W (TR 12413: 6 W).
        confidence: the interval's confidence (default 0.90).
        method: ``"t"`` (Student t, ``n - 1`` dof; default) or ``"bootstrap"``.
        resamples: bootstrap resamples (``method="bootstrap"``).
        n_points, spacing_ft: each course's points and spacing, ft (default: 401 at 1 ft,
            as the shipped random terrains).
        refine, xtol_mph, dt, smoothing, chunk_size, memory_mb, progress, devices,
            validate, journal: as :func:`~ridejax.speed_limit.speed_limit_surface`.

    Returns:
        A :class:`RoughnessLimits`.

    Raises:
        InputError: a bad level, count, seed, confidence or method (naming it), or what
            :func:`~ridejax.speed_limit.speed_limit_surface` refuses.
        ridejax.sweep.SweepInterrupted: Ctrl-C during the grid (its ``partial`` holds
            the finished chunks).
    """
    levels = check_levels(rms_in)
    n = _check_realizations(realizations)
    s = check_seed(seed)
    c = _check_confidence(confidence)
    _check_method(method)
    if method == "bootstrap" and (int(resamples) != resamples or resamples < 1):
        raise InputError("a whole number of resamples >= 1", field="resamples", value=resamples)
    courses = random_courses(levels, n, s, n_points=n_points, spacing_ft=spacing_ft)
    from .journal import as_grid_journal

    surf = speed_limit.speed_limit_surface(
        vehicle, courses, speeds_mph, limit_w=limit_w, refine=refine, xtol_mph=xtol_mph,
        dt=dt, smoothing=smoothing, chunk_size=chunk_size, memory_mb=memory_mb,
        progress=progress, devices=devices, validate=validate,
        journal=as_grid_journal(journal, "random course",
                                "ridejax.limit_uncertainty.limit_speed_by_roughness"))
    cr = surf.crossings
    status = tuple(tuple(cr.status[i * n:(i + 1) * n]) for i in range(levels.size))
    reached = np.array([[x == speed_limit.REACHED for x in row] for row in status])
    speeds = np.where(reached, np.asarray(cr.speed_mph, float).reshape(levels.size, n),
                      np.nan)
    rng = np.random.default_rng(np.random.SeedSequence(s, spawn_key=_BOOTSTRAP_KEY))
    mean, low, high, std, least = _summarize(
        status, speeds, float(surf.grid.speeds_mph.max()), confidence=c, method=method,
        resamples=int(resamples), rng=rng)
    seeds = np.array([[course_seed(s, x, r) for r in range(n)] for x in levels],
                     dtype=np.int64)
    return RoughnessLimits(
        vehicle_name=vehicle.name, rms_in=_frozen(levels), seed=s,
        course_seeds=_frozen(seeds), status=status, speeds_mph=_frozen(speeds),
        mean_mph=_frozen(mean), low_mph=_frozen(low), high_mph=_frozen(high),
        std_mph=_frozen(std), mean_at_least_mph=_frozen(least), confidence=c,
        method=method, resamples=int(resamples) if method == "bootstrap" else 0,
        limit_w=float(limit_w), n_points=int(n_points), spacing_ft=float(spacing_ft),
        surface=surf)
