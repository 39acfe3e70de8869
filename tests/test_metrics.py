"""Ride metrics (ridejax.metrics), each checked against an expectation of its own."""

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg
import scipy.optimize
import scipy.signal

from ridejax import filters, metrics
from ridejax.units import G

DT = 1e-3  # 1 kHz


def _sine(f_hz, amplitude, duration_s, dt=DT):
    t = np.arange(int(round(duration_s / dt))) * dt
    return amplitude * np.sin(2 * np.pi * f_hz * t)


def _steady_gain(y, f_hz, dt, tail):
    """Amplitude of the f_hz component of y over its last `tail` samples (least squares)."""
    t = np.arange(len(y))[-tail:] * dt
    basis = np.stack([np.sin(2 * np.pi * f_hz * t), np.cos(2 * np.pi * f_hz * t)], axis=1)
    coef = np.linalg.lstsq(basis, np.asarray(y)[-tail:], rcond=None)[0]
    return float(np.hypot(*coef))


def _ride_like_noise(seed, duration_s=20.0, dt=DT):
    """Broadband acceleration that starts and ends at rest: band-passed noise, tapered."""
    rng = np.random.default_rng(seed)
    n = int(round(duration_s / dt))
    b, a = scipy.signal.butter(2, [0.5, 40.0], btype="band", fs=1.0 / dt)
    x = scipy.signal.lfilter(b, a, rng.normal(size=n)) * 10.0
    return x * scipy.signal.windows.tukey(n, alpha=0.1)


# (a) sinusoids: time-domain absorbed power against |H|^2 A^2 / 2 ------------------------


def test_absorbed_power_of_sines_matches_weighting():
    freqs = [0.5, 1.0, 2.0, 4.5, 8.0, 20.0]  # whole cycles in 60 s
    amplitude = 3.0
    signals = np.stack([_sine(f, amplitude, 60.0) for f in freqs])
    power = np.asarray(jax.jit(jax.vmap(lambda x: metrics.absorbed_power_w(x, DT)))(signals))
    expected = np.asarray(metrics.absorbed_power_weighting(np.asarray(freqs))) * amplitude**2 / 2
    rel = power / expected - 1.0
    assert np.all(np.abs(rel) < 5e-3), rel
    # What is left is (1) the start transient, a fixed energy E so that the average over
    # T seconds is P + E/T, and (2) the piecewise-linear reading of the samples, which
    # scales the amplitude by sinc^2(f dt).  Averaging the same runs over their first
    # 30 s (valid mask) and extrapolating in 1/T removes (1); dividing out (2) must then
    # leave the steady-state power almost exactly.
    first_half = np.arange(signals.shape[1]) < signals.shape[1] // 2
    power_30 = np.asarray(
        jax.jit(jax.vmap(lambda x: metrics.absorbed_power_w(x, DT, first_half)))(signals)
    )
    steady = 2.0 * power - power_30
    rel_steady = steady / (expected * np.sinc(np.asarray(freqs) * DT) ** 4) - 1.0
    assert np.all(np.abs(rel_steady) < 1e-4), rel_steady


def test_absorbed_power_discretisation_is_step_independent():
    # The FOH discretisation is exact for piecewise-linear input: a 2 Hz sine read at
    # 100 Hz and at 10 kHz gives the same power once the sinc^2 interpolation loss is
    # divided out.
    f, amplitude = 2.0, 1.0
    out = []
    for dt in (1e-2, 1e-4):
        p = float(metrics.absorbed_power_w(_sine(f, amplitude, 60.0, dt), dt))
        out.append(p / np.sinc(f * dt) ** 4)
    assert out[0] == pytest.approx(out[1], rel=2e-4)


# (b) the continuous H(s) reproduces Chrono's discrete coefficients ------------------------


def test_bilinear_transform_recovers_chrono_coefficients():
    T = 1e-3
    b = np.array(
        [
            29 * T * (22 * T + 1),
            29 * T * (22 * T - 1),
            -29 * T * (22 * T + 1),
            -29 * T * (22 * T - 1),
        ]
    )
    q = 375 * T**2
    a = np.array(
        [
            (63 * T + 2) * (q + 24 * T + 2),
            (63 * T - 2) * (q + 24 * T + 2) + (63 * T + 2) * (750 * T**2 - 4),
            (63 * T + 2) * (q - 24 * T + 2) + (63 * T - 2) * (750 * T**2 - 4),
            (63 * T - 2) * (q - 24 * T + 2),
        ]
    )
    b, a = b / a[0], a / a[0]

    # Bilinear transform by hand: s = (2/T)(1 - w)/(1 + w), w = z^-1, times (1 + w)^3.
    def transform(coeffs_desc, order=3):
        out = np.zeros(order + 1)
        for power, c in enumerate(coeffs_desc[::-1]):
            term = np.polynomial.polynomial.polymul(
                np.polynomial.polynomial.polypow([1.0, -1.0], power),
                np.polynomial.polynomial.polypow([1.0, 1.0], order - power),
            )
            out[: len(term)] += c * (2.0 / T) ** power * term
        return out

    bd = transform(np.asarray(metrics.ABSORBED_POWER_NUM))
    ad = transform(np.asarray(metrics.ABSORBED_POWER_DEN))
    bd, ad = bd / ad[0], ad / ad[0]
    np.testing.assert_allclose(bd, b, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(ad, a, rtol=1e-12, atol=1e-15)
    # The same with scipy's implementation.
    bs, as_ = scipy.signal.bilinear(metrics.ABSORBED_POWER_NUM, metrics.ABSORBED_POWER_DEN, 1 / T)
    np.testing.assert_allclose(bs, b, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(as_, a, rtol=1e-12, atol=1e-15)


def test_weighting_constants_factor_as_documented():
    s = 1.7j  # any point: the polynomials are the stated factored forms
    num = np.polyval(metrics.ABSORBED_POWER_NUM, s)
    den = np.polyval(metrics.ABSORBED_POWER_DEN, s)
    assert num == pytest.approx(14.5 * s * (s + 44))
    assert den == pytest.approx((s + 63) * (s**2 + 24 * s + 750))
    w = 2 * np.pi * np.array([0.0, 0.3, 2.0, 4.5, 11.0, 80.0])
    h = np.polyval(metrics.ABSORBED_POWER_NUM, 1j * w)
    h = h / np.polyval(metrics.ABSORBED_POWER_DEN, 1j * w)
    np.testing.assert_allclose(
        metrics.absorbed_power_weighting(w / (2 * np.pi)), np.abs(h) ** 2, rtol=1e-13, atol=0
    )


# (c) the report's own power / RMS^2 ratios fall on the weighting near 2 Hz ------------------


@pytest.mark.parametrize(
    ("watts", "rms_g", "printed"),
    [(1.00, 0.15, 0.043), (5.02, 0.38, 0.034)],  # Appendix I BUMPS3; Figure 2 APG31
)
def test_report_power_to_rms_ratio_lies_near_2_hz(watts, rms_g, printed):
    ratio = watts / (rms_g * G) ** 2
    assert round(ratio, 3) == printed

    def weighting(f):
        return float(metrics.absorbed_power_weighting(f))

    # The weighting rises monotonically through the body-mode band (it meets these
    # values again above 8 Hz, on its falling side), so bracket the rising side only.
    f_root = scipy.optimize.brentq(lambda f: weighting(f) - ratio, 1.0, 4.0, xtol=1e-12)
    assert 1.5 < f_root < 3.0
    assert weighting(f_root) == pytest.approx(ratio, rel=1e-9)


# (d) Parseval ---------------------------------------------------------------------------


@pytest.mark.parametrize("n", [4096, 4097, 1001])
def test_psd_parseval(n):
    rng = np.random.default_rng(n)
    x = 0.7 + rng.normal(size=n) * 2.5
    f, s = metrics.psd(x, DT)
    df = 1.0 / (n * DT)
    assert f.shape == s.shape == (n // 2 + 1,)
    assert float(f[1] - f[0]) == pytest.approx(df)
    assert float(jnp.sum(s) * df) == pytest.approx(np.var(x), rel=1e-9)
    assert float(metrics.psd_area(x, DT)) == pytest.approx(np.std(x), rel=1e-9)
    # The same estimator as scipy's (rectangular window, mean removed, one-sided).
    fs, ss = scipy.signal.periodogram(x, fs=1 / DT, window="boxcar", detrend="constant")
    np.testing.assert_allclose(f, fs, rtol=1e-12)
    np.testing.assert_allclose(s, ss, rtol=1e-9, atol=1e-12 * ss.max())


# (e) time-domain route against the report's PSD route ----------------------------------------


@pytest.mark.parametrize("seed", [0, 1])
def test_absorbed_power_time_and_psd_routes_agree(seed):
    x = _ride_like_noise(seed)
    p_time = float(metrics.absorbed_power_w(x, DT))
    p_psd = float(metrics.absorbed_power_psd_w(x, DT))
    assert p_time > 0.1  # a meaningful level, in watts
    # Measured: 0.1 % apart (the FOH sinc^2 interpolation loss); the brief allows 1 %.
    assert p_time == pytest.approx(p_psd, rel=1e-2)


def test_absorbed_power_psd_ignores_the_mean():
    x = _ride_like_noise(3, duration_s=5.0)
    assert float(metrics.absorbed_power_psd_w(x + 12.0, DT)) == pytest.approx(
        float(metrics.absorbed_power_psd_w(x, DT)), rel=1e-12
    )


# (f) padded samples change nothing ----------------------------------------------------------


def _padded(x, n_pad, seed=0):
    rng = np.random.default_rng(seed)
    garbage = rng.normal(size=n_pad) * 1e6
    garbage[::7] = np.nan
    garbage[3::11] = np.inf
    xp = np.concatenate([x, garbage])
    valid = np.arange(len(xp)) < len(x)
    return xp, valid


def _all_metrics(x, valid=None, valid_count=None):
    return {
        "rms": metrics.rms_g(x, valid),
        "peak": metrics.peak_g(x, valid),
        "peak30": metrics.peak_g(x, valid, lowpass_hz=30.0, dt=DT),
        "power": metrics.absorbed_power_w(x, DT, valid),
        "wk": metrics.iso2631_wk_weighted_rms(x, DT, valid),
        "power_psd": metrics.absorbed_power_psd_w(x, DT, valid_count),
        "psd_area": metrics.psd_area(x, DT, valid_count),
    }


def test_valid_mask_makes_padding_invisible():
    x = _ride_like_noise(5, duration_s=2.0)
    xp, valid = _padded(x, 1500)
    # One jitted bundle per shape keeps the compile count (and the test time) down.
    got = jax.jit(partial(_all_metrics, valid_count=len(x)))(xp, valid)
    want = jax.jit(_all_metrics)(x)
    for name in want:
        assert np.isfinite(float(got[name])), name
        assert float(got[name]) == pytest.approx(float(want[name]), rel=1e-12, abs=0), name


def test_gradients_ignore_padding():
    x = _ride_like_noise(6, duration_s=2.0)
    xp, valid = _padded(x, 300)
    for fn in (
        lambda s: metrics.absorbed_power_w(s, DT, valid),
        lambda s: metrics.rms_g(s, valid),
        lambda s: metrics.peak_g(s, valid, lowpass_hz=30.0, dt=DT),
    ):
        g = np.asarray(jax.grad(fn)(jnp.asarray(xp)))
        assert np.all(np.isfinite(g))
        assert np.all(g[~valid] == 0.0)
        assert np.any(g[valid] != 0.0)


def test_rms_and_peak_values():
    a = np.array([0.0, 1.0, -3.0, 2.0]) * G
    assert float(metrics.rms_g(a)) == pytest.approx(np.sqrt(14.0 / 4.0))
    assert float(metrics.peak_g(a)) == pytest.approx(3.0)
    assert float(metrics.rms_g(a, np.array([True, True, False, False]))) == pytest.approx(
        np.sqrt(0.5)
    )
    with pytest.raises(ValueError, match="dt"):
        metrics.peak_g(a, lowpass_hz=30.0)


# (g) the Butterworth low-pass ----------------------------------------------------------------


@pytest.mark.parametrize("order", [1, 3, 4])
def test_lowpass_dc_gain_and_cutoff(order):
    step = metrics.lowpass(np.ones(3000), DT, 30.0, order)
    assert float(step[-1]) == pytest.approx(1.0, abs=1e-9)
    y = metrics.lowpass(_sine(30.0, 1.0, 3.0), DT, 30.0, order)
    gain_db = 20 * np.log10(_steady_gain(y, 30.0, DT, tail=1000))
    assert gain_db == pytest.approx(-3.0103, abs=1e-3)


def test_lowpass_magnitude_follows_butterworth():
    fc, n = 30.0, 4

    def gain(f):
        return _steady_gain(metrics.lowpass(_sine(f, 1.0, 3.0), DT, fc, n), f, DT, tail=1000)

    for f in (2.0, 10.0, 20.0, 25.0, 30.0):
        assert gain(f) == pytest.approx(1 / np.sqrt(1 + (f / fc) ** (2 * n)), abs=1e-3)
    # Above fc the bilinear warping steepens the roll-off: below the prototype, by < 3e-3.
    for f in (45.0, 60.0, 100.0):
        proto = 1 / np.sqrt(1 + (f / fc) ** (2 * n))
        assert proto - 3e-3 < gain(f) < proto


def test_lowpass_equals_scipy_butter():
    x = _ride_like_noise(7, duration_s=2.0)
    b, a = scipy.signal.butter(4, 30.0, fs=1 / DT)
    np.testing.assert_allclose(metrics.lowpass(x, DT), scipy.signal.lfilter(b, a, x), atol=1e-10)


def test_lowpass_rejects_cutoff_above_nyquist():
    with pytest.raises(ValueError, match="Nyquist"):
        metrics.lowpass(np.zeros(10), 0.01, 60.0)


# (h) gradients --------------------------------------------------------------------------------


def test_absorbed_power_gradient_matches_finite_difference():
    x = _ride_like_noise(8, duration_s=2.0)
    fn = jax.jit(lambda s: metrics.absorbed_power_w(s, DT))
    g = np.asarray(jax.grad(fn)(jnp.asarray(x)))
    eps = 1e-3
    for k in (0, 17, 400, 1203, len(x) - 1):
        e = np.zeros_like(x)
        e[k] = eps
        fd = (float(fn(x + e)) - float(fn(x - e))) / (2 * eps)
        # The power is quadratic in the signal: the central difference is exact.
        assert g[k] == pytest.approx(fd, rel=1e-7, abs=1e-14)
    # The last sample still moves the power (y[k] depends on u[k] through the ramp).
    assert g[-1] != 0.0


# (i) jit and vmap --------------------------------------------------------------------------------


def test_jit_vmap_equal_loop():
    lengths = [1500, 1200, 900, 1500]
    n = max(lengths)
    batch = np.zeros((len(lengths), n))
    for i, m in enumerate(lengths):
        batch[i, :m] = _ride_like_noise(20 + i, duration_s=m * DT)
        batch[i, m:] = 1e3 * (i + 1)  # padding that must not count
    valid = np.arange(n)[None, :] < np.asarray(lengths)[:, None]

    def fn(x, v=None):
        out = _all_metrics(x, v)
        del out["power_psd"], out["psd_area"]  # need a concrete length: checked below
        return out

    batched = jax.jit(jax.vmap(fn))(batch, valid)
    single = jax.jit(fn)  # jitted too: eager calls would compile each metric separately
    looped = [single(batch[i], valid[i]) for i in range(len(lengths))]
    for name in batched:
        np.testing.assert_allclose(
            batched[name], [float(o[name]) for o in looped], rtol=1e-12, err_msg=name
        )

    f_b, s_b = jax.jit(jax.vmap(lambda x: metrics.psd(x, DT)))(batch)
    for i in range(len(lengths)):
        f_i, s_i = metrics.psd(batch[i], DT)
        np.testing.assert_allclose(f_b[i], f_i, rtol=1e-12)
        np.testing.assert_allclose(s_b[i], s_i, rtol=1e-12, atol=1e-12 * float(s_i.max()))
    p_b = jax.jit(jax.vmap(lambda x: metrics.absorbed_power_psd_w(x, DT)))(batch)
    p_l = [float(metrics.absorbed_power_psd_w(batch[i], DT)) for i in range(len(lengths))]
    np.testing.assert_allclose(p_b, p_l, rtol=1e-12)


def test_dt_must_be_static():
    x = jnp.zeros(10)
    with pytest.raises(TypeError, match="static"):
        jax.jit(metrics.absorbed_power_w)(x, 1e-3)


# internals and the optional ISO 2631-1 weighted RMS ---------------------------------------------


def test_expm_matches_scipy():
    rng = np.random.default_rng(1)
    for scale in (1e-3, 1.0, 50.0):
        m = rng.normal(size=(5, 5)) * scale
        want = scipy.linalg.expm(m)
        got = filters._expm(m)
        np.testing.assert_allclose(got, want, rtol=1e-11, atol=1e-13 * np.abs(want).max())


def test_iso2631_wk_matches_standard_table():
    # ISO 2631-1:1997 Table 3, Wk x 1000 at nominal one-third-octave frequencies.
    table = {
        0.5: 418, 1.0: 482, 2.0: 531, 4.0: 967, 5.0: 1039, 8.0: 1036,
        10.0: 988, 16.0: 768, 20.0: 636, 31.5: 405, 63.0: 186,
    }  # fmt: skip
    f = np.array(list(table))
    np.testing.assert_allclose(
        metrics._wk_weighting(f), np.array(list(table.values())) / 1000, atol=1.5e-3
    )
    # Time domain: a steady sine reads amplitude |Wk| / sqrt(2).
    for f_hz in (1.0, 5.0, 16.0):
        x = _sine(f_hz, 2.0, 40.0)
        got = float(metrics.iso2631_wk_weighted_rms(x, DT))
        want = 2.0 * float(metrics._wk_weighting(f_hz)) / np.sqrt(2) * np.sinc(f_hz * DT) ** 2
        assert got == pytest.approx(want, rel=5e-3)
