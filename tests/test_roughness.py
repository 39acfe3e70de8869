"""Random terrain of stated RMS roughness, and the shipped random set (terrains/random/)."""

import importlib.util

import numpy as np
import pytest
from helpers import TERRAINS

from ridejax.cards import format_terrain, parse_terrain, read_terrain, write_terrain
from ridejax.catalog import catalog, load_terrain
from ridejax.errors import InputError
from ridejax.roughness import random_name, random_profile
from ridejax.terrain import rms_roughness_in

# Elevations are rounded to 1e-6 ft; a perturbation of at most 5e-7 ft moves an RMS by
# at most that much (triangle inequality; the detrending is a projection, which cannot
# enlarge it): 5e-7 ft = 6e-6 in.
RMS_TOL_IN = 6e-6


def _detrended_rms_in(z, dx):
    # Independent of ridejax: numpy's polyfit line.
    s = np.arange(len(z)) * dx
    r = z - np.polyval(np.polyfit(s, z, 1), s)
    return float(np.sqrt(np.mean(r * r)) * 12.0)


@pytest.mark.parametrize("rms, n, dx", [(0.5, 401, 1.0), (2.0, 201, 0.5), (5.0, 64, 1.0),
                                        (1.234, 1000, 0.25)])
def test_rms_is_the_stated_one(rms, n, dx):
    t = random_profile(rms, seed=3, n_points=n, spacing_ft=dx)
    z = np.asarray(t.elevation)
    assert t.n_points == n and float(t.spacing) == dx
    assert abs(_detrended_rms_in(z, dx) - rms) <= RMS_TOL_IN
    assert abs(rms_roughness_in(t) - rms) <= RMS_TOL_IN
    assert z[0] == 0.0  # starts at the level run-in's elevation
    # On the 1e-6 ft grid, so the card text (6 decimals) reads back exactly.
    np.testing.assert_array_equal(z, np.round(z, 6))


def test_seeded_and_reproducible():
    a = random_profile(2.0, seed=11)
    b = random_profile(2.0, seed=11)
    c = random_profile(2.0, seed=12)
    np.testing.assert_array_equal(np.asarray(a.elevation), np.asarray(b.elevation))
    assert np.abs(np.asarray(a.elevation) - np.asarray(c.elevation)).max() > 0.01


def test_spectrum_follows_the_power_law_inside_the_band_and_is_empty_outside():
    # The generator's harmonics sit on the DFT grid of the N-point table, so the DFT of
    # the profile shows each amplitude in its own bin: |Z_k|^2 ~ S(n_k) ~ k^-2 in the
    # band.  Outside it, only the removed trend line leaks in (its DFT falls as 1/k).
    n, dx, lam_min, lam_max = 512, 1.0, 4.0, 64.0
    t = random_profile(3.0, seed=5, n_points=n, spacing_ft=dx, wavelength_min_ft=lam_min,
                       wavelength_max_ft=lam_max, waviness=2.0)
    z = np.asarray(t.elevation)
    p = np.abs(np.fft.rfft(z - z.mean())) ** 2
    k = np.arange(p.size)
    f = k / (n * dx)
    band = (f >= 1 / lam_max) & (f <= 1 / lam_min)
    slope = np.polyfit(np.log(k[band]), np.log(p[band]), 1)[0]
    assert slope == pytest.approx(-2.0, abs=0.05)
    assert p[~band & (k > 0)].sum() < 0.01 * p[band].sum()
    steep = random_profile(3.0, seed=5, n_points=n, spacing_ft=dx, wavelength_min_ft=lam_min,
                           wavelength_max_ft=lam_max, waviness=3.0)
    ps = np.abs(np.fft.rfft(np.asarray(steep.elevation))) ** 2
    assert np.polyfit(np.log(k[band]), np.log(ps[band]), 1)[0] == pytest.approx(-3.0, abs=0.05)


def test_written_as_a_classic_terrain_file(tmp_path):
    t = random_profile(1.5, seed=150, n_points=101)
    path = write_terrain(t, tmp_path / "R.ter")
    back = read_terrain(path)
    np.testing.assert_array_equal(np.asarray(back.elevation), np.asarray(t.elevation))
    assert float(back.spacing) == 1.0 and back.label == t.label
    assert len(t.label) <= 50 and "1.50 IN RMS" in t.label


def test_bad_requests_are_input_errors():
    with pytest.raises(InputError, match="rms_in"):
        random_profile(0.0, seed=1)
    with pytest.raises(InputError, match="n_points"):
        random_profile(1.0, seed=1, n_points=4)
    with pytest.raises(InputError, match="wavelength_min_ft"):
        random_profile(1.0, seed=1, spacing_ft=1.0, wavelength_min_ft=1.0)
    with pytest.raises(InputError, match="wavelength_max_ft"):
        random_profile(1.0, seed=1, wavelength_min_ft=10.0, wavelength_max_ft=5.0)
    with pytest.raises(InputError, match="harmonic"):
        random_profile(1.0, seed=1, n_points=20, wavelength_min_ft=30.0,
                       wavelength_max_ft=35.0)


# -- the shipped set -----------------------------------------------------------------------

RANDOM = TERRAINS / "random"


def test_shipped_set_spans_half_to_five_inches_and_is_named_for_it():
    files = sorted(RANDOM.glob("*.ter"))
    assert len(files) >= 10
    rms = []
    for f in files:
        t = read_terrain(f)
        assert t.n_points == 401 and float(t.spacing) == 1.0
        stated = int(f.stem[4:]) / 100.0  # RAND250 -> 2.50 in
        assert f.stem == random_name(stated)
        assert abs(rms_roughness_in(t) - stated) <= RMS_TOL_IN
        assert "RANDOM" in t.label
        rms.append(stated)
    assert min(rms) == 0.5 and max(rms) == 5.0


def test_shipped_set_is_what_make_random_writes():
    spec = importlib.util.spec_from_file_location("make_random", TERRAINS / "make_random.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    for name, t in mod.build().items():
        assert format_terrain(t) == (RANDOM / f"{name}.ter").read_text(), name
    assert mod.main(["--check"]) == 0


def test_load_terrain_finds_the_random_set_by_name():
    t = load_terrain("rand200")
    assert t.name == "RAND200" and abs(t.rms_in() - 2.0) <= RMS_TOL_IN
    np.testing.assert_array_equal(np.asarray(load_terrain("RAND200.ter").elevation),
                                  np.asarray(t.elevation))
    assert parse_terrain((RANDOM / "RAND200.ter").read_text()).n_points == 401
    names = {e["name"] for e in catalog()}
    assert {"RAND050", "RAND500", "ROUND6"} <= names
    # The top folder keeps its names; the subfolder is searched, not substituted.
    assert load_terrain("round6").n_points == 132
