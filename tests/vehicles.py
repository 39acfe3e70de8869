"""The validation vehicles of the reference matrix, built in Python (model units).

Three vehicles that between them exercise every part of the pitch-plane model: the
Appendix I jeep (two wheels, kinked spring and damper), a tracked vehicle (six road
wheels, a sprocket, springs with a bump stop, dampers on some stations only, one of them
one-way) and a three-axle tractor (a walking-beam tandem and a fifth-wheel hitch).

These are *validation* vehicles with plausible numbers, not data of real vehicles.
Weights and the pitch inertia are whole-vehicle values, as on the card; every curve is
given in model units (lb, ft, ft/s), with the engineering values in the comments.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from helpers import jeep as _jeep

from ridejax.catalog import load_terrain
from ridejax.curves import PiecewiseLinear
from ridejax.terrain import Terrain
from ridejax.vehicle import Damper, Hitch, Sprocket, Tandem, Vehicle, Wheel

__all__ = ["jeep", "tracked6", "truck_tandem_hitch", "VEHICLES", "SPEEDS_MPH", "random_terrain",
           "matrix_terrains"]

IN = 1.0 / 12.0


def _line(slope: float) -> PiecewiseLinear:
    """A straight line through the origin (tire curves: zero force at zero)."""
    return PiecewiseLinear([0.0], [0.0], slope)


def _spring(rate_lb_in: float, stop_in: float, stop_rate_lb_in: float) -> PiecewiseLinear:
    """Linear spring (also in extension) up to a jounce stop at ``stop_in``, then stiff."""
    k = rate_lb_in * 12.0
    return PiecewiseLinear([0.0, stop_in * IN], [0.0, k * stop_in * IN], k, stop_rate_lb_in * 12.0)


def jeep() -> Vehicle:
    """The Appendix I M151A1 test jeep (READING-NOTES table; ``tests/helpers.jeep``).

    2710 / 410 lb sprung / unsprung, 719 slug-ft^2; wheels 44 in ahead of and 40 in
    behind the CG; spring 143 lb/in with a 4200 lb/in jounce stop at 10 in; two-way
    damper (-34.8 in/s, -480 lb), (0, 0), (14.4 in/s, 200 lb), flat outside; tire
    675 lb/in and 0.75 lb-s/in; 32 in bridging diameter.
    """
    return _jeep()


def tracked6() -> Vehicle:
    """A six-road-wheel-per-side tracked vehicle with a sprocket (no tandems).

    Numbers in the class of a 25-ton tracked carrier (think M2/M113/M60 family, scaled):

    * sprung weight 44 000 lb, unsprung 4 200 lb (350 lb per road-wheel station: wheel,
      arm and a share of the track), sprung pitch inertia 55 000 slug-ft^2 (about
      ``m (L^2 + H^2) / 12`` for a 21 ft by 8 ft hull);
    * road wheels every 30 in at x = +78, +48, +18, -12, -42, -72 in from the CG
      (12.5 ft track contact length);
    * torsion-bar springs, 450 lb/in at the wheel (body heave near 1.1 Hz), a 14 in
      jounce stop (6 in of travel above the static 8.1 in deflection) and then
      6000 lb/in (the bump stop);
    * dampers on stations 1, 2 (two-way: rebound (-18 in/s, -1500 lb), (0, 0),
      compression (12 in/s, 1000 lb), blow-off slopes 200 and 300 lb-s/ft outside) and
      6 (one-way, compression only: (0, 0), (12 in/s, 1200 lb), then 300 lb-s/ft);
      stations 3-5 have none;
    * "tire" = the road-wheel rubber and track pad in series: 8000 lb/in, 20 lb-s/in;
    * bridging diameter 31 in: twice (road-wheel radius 12.5 in + track 3 in);
    * sprocket (the idler-sprocket point that can strike an obstacle) 24 in ahead of
      the front road wheel, 4 in static clearance, 5000 lb/in contact rate;
    * driver 60 in ahead of the CG and 12 in up.
    """
    spring = _spring(450.0, 14.0, 6000.0)
    two_way = Damper(
        PiecewiseLinear([-1.5, 0.0, 1.0], [-1500.0, 0.0, 1000.0], 200.0, 300.0), True
    )
    one_way = Damper(PiecewiseLinear([0.0, 1.0], [0.0, 1200.0], 1200.0, 300.0), False)
    dampers = [two_way, two_way, None, None, None, one_way]
    xs_in = [78.0, 48.0, 18.0, -12.0, -42.0, -72.0]
    pad_k, pad_c = _line(8000.0 * 12.0), _line(20.0 * 12.0)
    wheels = tuple(
        Wheel(jnp.asarray(x * IN), jnp.asarray(350.0), spring, d, pad_k, pad_c)
        for x, d in zip(xs_in, dampers, strict=True)
    )
    return Vehicle(
        name="TRACKED6 VALIDATION VEHICLE",
        sprung_weight=jnp.asarray(44000.0),
        pitch_inertia=jnp.asarray(55000.0),
        driver_x=jnp.asarray(60.0 * IN),
        driver_y=jnp.asarray(12.0 * IN),
        wheels=wheels,
        sprocket=Sprocket(
            clearance=jnp.asarray(4.0 * IN), x=jnp.asarray(102.0 * IN), rate=jnp.asarray(60000.0)
        ),
        tire_diameter=jnp.asarray(31.0 * IN),
    )


def truck_tandem_hitch() -> Vehicle:
    """A three-axle (6x4) tractor: front axle, a walking-beam tandem, a fifth wheel.

    * sprung weight 30 000 lb (the static kingpin load included, as the model's hitch
      requires), unsprung 5 200 lb (front axle 1 200 lb, each rear axle 2 000 lb),
      sprung pitch inertia 30 000 slug-ft^2;
    * front axle 108 in ahead of the CG; tandem pivot (trunnion) 72 in behind it, beam
      arms 27 in, so the rear axles are at -45 and -99 in; static loads per side:
      6000 lb front, 4500 lb on each tandem wheel (moment balance about the pivot);
    * front leaf spring 1500 lb/in, jounce stop at 7 in (3 in above static), then
      15 000 lb/in; two-way shock (-12 in/s, -600 lb), (0, 0), (12 in/s, 300 lb),
      100 lb-s/ft outside;
    * tandem springs (wheel to beam end) 2000 lb/in, jounce stop at 4 in, then
      20 000 lb/in; no dampers on the tandem (the beam pitch is damped by the tires);
      beam pitch inertia 20 slug-ft^2;
    * tires 4500 lb/in front (single), 9000 lb/in rear (duals), 10 / 20 lb-s/in;
      40 in bridging diameter;
    * fifth-wheel hitch 66 in behind the CG: 1000 lb/in, 25 lb-s/in to the trailer
      reference (see :class:`ridejax.vehicle.Hitch`);
    * driver 84 in ahead of the CG and 36 in up (cab over the front axle).
    """
    front_spring = _spring(1500.0, 7.0, 15000.0)
    rear_spring = _spring(2000.0, 4.0, 20000.0)
    shock = Damper(PiecewiseLinear([-1.0, 0.0, 1.0], [-600.0, 0.0, 300.0], 100.0, 100.0), True)
    wheels = (
        Wheel(jnp.asarray(108.0 * IN), jnp.asarray(600.0), front_spring, shock,
              _line(4500.0 * 12.0), _line(10.0 * 12.0)),
        Wheel(jnp.asarray(-45.0 * IN), jnp.asarray(1000.0), rear_spring, None,
              _line(9000.0 * 12.0), _line(20.0 * 12.0)),
        Wheel(jnp.asarray(-99.0 * IN), jnp.asarray(1000.0), rear_spring, None,
              _line(9000.0 * 12.0), _line(20.0 * 12.0)),
    )
    return Vehicle(
        name="3-AXLE TRACTOR, TANDEM, FIFTH WHEEL",
        sprung_weight=jnp.asarray(30000.0),
        pitch_inertia=jnp.asarray(30000.0),
        driver_x=jnp.asarray(84.0 * IN),
        driver_y=jnp.asarray(36.0 * IN),
        wheels=wheels,
        tandems=(Tandem(1, jnp.asarray(20.0), jnp.asarray(27.0 * IN), jnp.asarray(-72.0 * IN)),),
        hitch=Hitch(jnp.asarray(-66.0 * IN), jnp.asarray(12000.0), jnp.asarray(300.0)),
        tire_diameter=jnp.asarray(40.0 * IN),
    )


VEHICLES = {"jeep": jeep, "tracked6": tracked6, "truck": truck_tandem_hitch}
"""The matrix's vehicles by short name."""

SPEEDS_MPH = {"jeep": (5.0, 10.0, 20.0), "tracked6": (5.0, 10.0, 20.0), "truck": (5.0, 10.0, 20.0)}
"""The matrix's speeds per vehicle, mph (cross-country speeds: on the 2 in RMS profile at 30 mph
the tractor's axles leave the ground by up to a foot and the run turns chaotic)."""


def random_terrain(rms_in: float = 2.0, *, seed: int = 12413, spacing_ft: float = 0.5,
                   length_ft: float = 200.0, n_waves: int = 200) -> Terrain:
    """A seeded random profile of ``rms_in`` inches RMS (detrended), level-started.

    A sum of ``n_waves`` sinusoids with wavelengths log-spaced between 2 and 60 ft and
    random phases, amplitudes ``~ 1/k`` (a displacement PSD ``~ 1/k^2``; with log-spaced
    wavelengths each wave stands for a band ``dk ~ k``, so this is a PSD ``~ k^-3``
    per unit k, rough enough to load the tires and dampers hard), sampled every
    ``spacing_ft``; the least-squares line is removed, the RMS scaled to ``rms_in`` and
    the profile shifted to start at 0.  A stand-in until a proper generator exists.
    """
    rng = np.random.default_rng(seed)
    s = np.arange(int(round(length_ft / spacing_ft)) + 1) * spacing_ft
    k = 2.0 * np.pi / np.geomspace(2.0, 60.0, n_waves)
    phase = rng.uniform(0.0, 2.0 * np.pi, n_waves)
    z = (np.sin(np.outer(s, k) + phase) / k).sum(axis=1)
    a = np.vstack([s, np.ones_like(s)]).T
    coef, *_ = np.linalg.lstsq(a, z, rcond=None)
    z = z - a @ coef
    z *= (rms_in / 12.0) / np.sqrt(np.mean(z**2))
    z -= z[0]
    return Terrain(np.round(z, 6), spacing_ft, label=f"RANDOM {rms_in:g} IN RMS (SEEDED)",
                   name=f"RANDOM{rms_in:g}")


def matrix_terrains() -> dict[str, Terrain]:
    """The matrix's four terrains: level, a semicircle, a bump course, a random profile."""
    return {
        "LEVELRD": load_terrain("LEVELRD"),
        "ROUND6": load_terrain("ROUND6"),
        "BUMPS3": load_terrain("BUMPS3"),
        "RANDOM2": random_terrain(2.0),
    }
