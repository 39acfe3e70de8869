"""BANALYZE: signals by name against hand combinations of the record, statistics against
NumPy, Parseval, OTHER parsing, the absorbed-power refusal, the menu and the CLI outputs.

Most checks use a synthetic record (analytic time histories written in the
``save_record`` layout), so the expected signal is a formula of known arrays; one real
run (the jeep over ROUND6) checks the point kinematics against the driver acceleration
the simulation itself stored, and the damper velocity against the time derivative of
the spring deflection.
"""

from __future__ import annotations

import io
import json

import matplotlib.image as mpimg
import numpy as np
import pytest

import ridejax
from ridejax import cli, metrics
from ridejax.analyze import (
    PrintReport,
    RunRecord,
    absorbed_power,
    other_signal,
    parse_other,
    psd_lines,
    psd_table,
    run_menu,
    signal,
    statistics,
    stats_lines,
)
from ridejax.bcret import DialogueEnded
from ridejax.errors import InputError
from ridejax.run import record_items

DT = 1.0e-3
N = 4001  # 4 s at 1 kHz


def make_record(path, *, tandem: bool = False):
    """A record file of analytic motions: positions and their exact derivatives.

    Wheels at x = +5, -2, -7 ft; with ``tandem`` wheels 2 and 3 are a beam with pivot
    -4.5 ft and arm 2.5 ft.
    """
    t = np.arange(N) * DT
    w1, w2, w3 = 2 * np.pi * 1.3, 2 * np.pi * 2.1, 2 * np.pi * 7.0
    z = 0.2 * np.sin(w1 * t) - 0.4
    th = 0.03 * np.sin(w2 * t + 0.3)
    phi = 0.02 * np.sin(w3 * t)
    cols, xs = [], [5.0, -2.0, -7.0]

    def motion(q, qd, qdd):
        return [qdd, qd, q]

    cols += motion(z, 0.2 * w1 * np.cos(w1 * t), -0.2 * w1**2 * np.sin(w1 * t))
    cols += motion(th, 0.03 * w2 * np.cos(w2 * t + 0.3), -0.03 * w2**2 * np.sin(w2 * t + 0.3))
    for i, _ in enumerate(xs):
        om = 2 * np.pi * (3.0 + 2 * i)
        w = 0.05 * np.sin(om * t + i) - 0.5
        cols += motion(w, 0.05 * om * np.cos(om * t + i), -0.05 * om**2 * np.sin(om * t + i))
        cols.append(0.1 * np.sin(0.5 * om * t) ** 2)  # profile
    items = record_items(len(xs))
    data = {
        "record": np.stack(cols, axis=1), "t": t,
        "item_names": np.array([d for d, _ in items]),
        "item_units": np.array([u for _, u in items]),
        "vehicle_name": np.array("SYNTHETIC"), "terrain_label": np.array("ANALYTIC"),
        "terrain_name": np.array("NONE"), "sample_rate_hz": np.array(1.0 / DT),
        "speed_mph": np.array(10.0), "length_of_run_s": np.array(t[-1]),
        "driver_accel_fps2": np.zeros(N), "driver_x_ft": np.array(1.0),
        "driver_y_ft": np.array(0.5), "wheel_x_ft": np.array(xs),
        "tandem_pitch_rad": phi[:, None] if tandem else np.zeros((N, 0)),
        "tandem_front": np.array([1] if tandem else [], dtype=int),
        "tandem_arm_ft": np.array([2.5] if tandem else []),
        "tandem_pivot_x_ft": np.array([-4.5] if tandem else []),
        "static_q": np.zeros(5 + tandem), "metrics_json": np.array(json.dumps({})),
    }
    np.savez(path, **data)
    return path, {"t": t, "phi": phi, "phid": 0.02 * w3 * np.cos(w3 * t)}


@pytest.fixture(scope="module")
def rec(tmp_path_factory):
    path, _ = make_record(tmp_path_factory.mktemp("rec") / "syn.npz")
    return RunRecord.load(path)


@pytest.fixture(scope="module")
def tandem_rec(tmp_path_factory):
    path, truth = make_record(tmp_path_factory.mktemp("rec") / "tan.npz", tandem=True)
    return RunRecord.load(path), truth


@pytest.fixture(scope="module")
def real(tmp_path_factory):
    res = ridejax.ride(ridejax.load_vehicle("m151a1"), ridejax.load_terrain("ROUND6"), 10.0)
    path = ridejax.save_record(res, tmp_path_factory.mktemp("real") / "round6.npz")
    return RunRecord.load(path)


def col(rec, k):
    return np.asarray(rec.data["record"])[:, k - 1]


# -- signal algebra against the stored arrays -------------------------------------------


@pytest.mark.parametrize("name, item, units", [
    ("CG vertical acceleration", 1, "ft/s^2"), ("cg vertical vel", 2, "ft/s"),
    ("cg disp", 3, "ft"), ("cg pitch accel", 4, "rad/s^2"), ("CG PITCH VELOCITY", 5, "rad/s"),
    ("pitch", 6, "rad"), ("wheel 2 vertical acceleration", 11, "ft/s^2"),
    ("wheel 3 velocity", 16, "ft/s"), ("wheel 1 position", 9, "ft"),
    ("profile under wheel 3", 18, "ft"), ("wheel 2 profile", 14, "ft"), ("item 7", 7, "ft/sec^2"),
])
def test_named_items(rec, name, item, units):
    s = signal(rec, name)
    np.testing.assert_array_equal(s.values, col(rec, item))
    assert s.units == units


def test_inches(rec):
    s = signal(rec, "wheel 1 position in inches")
    np.testing.assert_allclose(s.values, 12.0 * col(rec, 9), rtol=1e-15)
    assert s.units == "in"
    assert signal(rec, "cg vertical acceleration", inches=True).units == "in/s^2"


def test_hull_point(rec):
    x_in, y_in = 30.0, -6.0
    x, y = x_in / 12, y_in / 12
    z, zd, zdd = col(rec, 3), col(rec, 2), col(rec, 1)
    th, thd, thdd = col(rec, 6), col(rec, 5), col(rec, 4)
    disp = signal(rec, f"point {x_in:g},{y_in:g} vertical displacement").values
    np.testing.assert_allclose(disp, z + x * np.sin(th) + y * (np.cos(th) - 1), rtol=1e-14)
    vel = signal(rec, "point 30 -6 vertical velocity").values
    np.testing.assert_allclose(vel, zd + (x * np.cos(th) - y * np.sin(th)) * thd, rtol=1e-12,
                               atol=1e-14)
    acc = signal(rec, "hull point 30,-6 vertical accel").values
    hand = (zdd + x * (np.cos(th) * thdd - np.sin(th) * thd**2)
            - y * (np.sin(th) * thdd + np.cos(th) * thd**2))
    np.testing.assert_allclose(acc, hand, rtol=1e-12, atol=1e-13)
    assert signal(rec, "point 30,-6 vertical acceleration").vertical_acceleration
    np.testing.assert_array_equal(signal(rec, "point 0,0 vertical acceleration").values,
                                  col(rec, 1))


def test_spring_and_damper_and_tire(rec):
    z, zd, th, thd = col(rec, 3), col(rec, 2), col(rec, 6), col(rec, 5)
    d2 = signal(rec, "wheel 2 spring deflection").values
    np.testing.assert_allclose(d2, col(rec, 13) - (z - 2.0 * np.sin(th)), rtol=1e-14)
    v2 = signal(rec, "wheel 2 damper velocity").values
    np.testing.assert_allclose(v2, col(rec, 12) - (zd - 2.0 * np.cos(th) * thd), rtol=1e-13)
    t1 = signal(rec, "wheel 1 tire deflection in inches").values
    np.testing.assert_allclose(t1, 12 * (col(rec, 10) - col(rec, 9)), rtol=1e-14)
    same = signal(rec, "wheel 2 to chassis displacement").values
    np.testing.assert_array_equal(same, d2)


def test_tandem_wheels_use_the_beam_end(tandem_rec):
    rec, truth = tandem_rec
    z, zd, th, thd = col(rec, 3), col(rec, 2), col(rec, 6), col(rec, 5)
    phi, phid = truth["phi"], truth["phid"]
    d3 = signal(rec, "wheel 3 spring deflection").values
    np.testing.assert_allclose(d3, col(rec, 17) - (z - 4.5 * np.sin(th) - 2.5 * np.sin(phi)),
                               rtol=1e-14)
    v2 = signal(rec, "wheel 2 damper velocity").values
    exact = col(rec, 12) - (zd - 4.5 * np.cos(th) * thd + 2.5 * np.cos(phi) * phid)
    # The beam's pitch rate is differentiated from its pitch: central differences err by
    # phi''' dt^2 / 6 = 0.02 w^3 dt^2 / 6 ~ 3.5e-7 rad/s inside, about twice that at the
    # second-order one-sided ends; times the 2.5 ft arm.
    bound = 2.5 * 0.02 * (2 * np.pi * 7) ** 3 * DT**2 / 6
    assert np.max(np.abs(v2 - exact)[1:-1]) < 1.01 * bound
    assert np.max(np.abs(v2 - exact)) < 2.1 * bound
    # Wheel 1 is not on the beam.
    d1 = signal(rec, "wheel 1 spring deflection").values
    np.testing.assert_allclose(d1, col(rec, 9) - (z + 5.0 * np.sin(th)), rtol=1e-14)


def test_real_run_driver_and_damper(real):
    drv = signal(real, "driver vertical acceleration").values
    stored = np.asarray(real.data["driver_accel_fps2"])
    # The simulation's own driver acceleration from the same states: equal to rounding.
    np.testing.assert_allclose(drv, stored, rtol=0, atol=1e-9 * np.max(np.abs(stored)))
    d = signal(real, "wheel 1 spring deflection").values
    v = signal(real, "wheel 1 damper velocity").values
    dt = real.dt
    err = np.abs(np.gradient(d, dt) - v)[2:-2]
    # The damper velocity must be the time derivative of the spring deflection.  Central
    # differences of the samples err by at most dt^2/6 max|d'''| over the step; d''' is
    # estimated from the record's own accelerations (d'' = wheel accel - attachment
    # accel, differentiated once), independent of the velocity items.  The sampled d'''
    # is an average over 2 dt and reads low next to a kink of d'' (tire contact): hence
    # the factor 2 and the 5-sample window (1.6 is the largest ratio seen); the floor
    # covers rounding.
    th, thd, thdd = col(real, 6), col(real, 5), col(real, 4)
    x1 = float(real.data["wheel_x_ft"][0])
    d2 = col(real, 7) - (col(real, 1) + x1 * (np.cos(th) * thdd - np.sin(th) * thd**2))
    d3 = np.abs(np.gradient(d2, dt))
    d3max = np.maximum.reduce([np.roll(d3, k) for k in (-2, -1, 0, 1, 2)])[2:-2]
    assert np.all(err <= 2.0 * dt**2 / 6.0 * d3max + 1e-9 * np.max(np.abs(v)))


def test_unknown_signals_are_refused(rec):
    for bad in ("wheel 4 spring deflection", "wheel 0 position", "item 19", "item 0",
                "cg roll", "point 1 vertical acceleration"):
        with pytest.raises(InputError):
            signal(rec, bad)


# -- OTHER ------------------------------------------------------------------------------


def test_parse_other():
    assert parse_other("12*item9 - 12*item3") == [(9, 12.0), (3, -12.0)]
    assert parse_other(" #1 + 0.5 * item 4 -2.5e-1*#10") == [(1, 1.0), (4, 0.5), (10, -0.25)]
    assert parse_other("-item2") == [(2, -1.0)]


@pytest.mark.parametrize("bad", ["", "item1 item2", "12*9", "2**item3", "item1+item2+item3+item4",
                                 "__import__('os').system('true')", "item1 + ", "sin(item1)",
                                 "item1; item2"])
def test_parse_other_refuses(bad):
    with pytest.raises(InputError):
        parse_other(bad)


def test_other_signal_is_the_hand_combination(rec):
    s = other_signal(rec, parse_other("12*item9 - 12*item3 + 0.5*item6"), "w1 rel", "in")
    np.testing.assert_allclose(s.values, 12 * col(rec, 9) - 12 * col(rec, 3) + 0.5 * col(rec, 6),
                               rtol=1e-14)
    assert s.label == "W1 REL" and s.units == "in" and not s.vertical_acceleration
    with pytest.raises(InputError):
        other_signal(rec, [(19, 1.0)], "x", "ft")


# -- processing -------------------------------------------------------------------------


def test_statistics_against_numpy(rec):
    s = signal(rec, "wheel 2 spring deflection")
    x = s.values
    st = statistics(s)
    assert st["n"] == x.size == N
    assert st["min"] == np.min(x) and st["max"] == np.max(x)
    assert st["mean"] == pytest.approx(np.mean(x), rel=1e-15)
    assert st["rms"] == pytest.approx(np.sqrt(np.mean(x**2)), rel=1e-15)


@pytest.mark.parametrize("name", ["wheel 2 spring deflection", "cg vertical acceleration",
                                  "pitch"])
def test_psd_area_is_the_variance(rec, name):
    s = signal(rec, name)
    f, psd, df = psd_table(s, rec.dt)
    assert df == pytest.approx(1.0 / (N * DT), rel=1e-15)
    assert np.sum(psd) * df == pytest.approx(np.var(s.values), rel=1e-9)
    np.testing.assert_allclose(np.diff(f), df, rtol=1e-9)


def test_absorbed_power(rec):
    s = signal(rec, "cg vertical acceleration")
    p_time, p_psd = absorbed_power(s, rec.dt)
    assert p_time == pytest.approx(float(metrics.absorbed_power_w(col(rec, 1), DT)), rel=1e-12)
    assert p_psd == pytest.approx(float(metrics.absorbed_power_psd_w(col(rec, 1), DT)), rel=1e-12)
    ok = other_signal(rec, parse_other("item1 + 2*item4"), "front accel", "ft/sec^2")
    assert absorbed_power(ok, rec.dt)[0] > 0


@pytest.mark.parametrize("name, inches", [("wheel 1 spring deflection", False),
                                          ("cg vertical acceleration", True),
                                          ("pitch accel", False), ("cg vertical velocity", False)])
def test_absorbed_power_refused(rec, name, inches):
    with pytest.raises(InputError, match="vertical acceleration in ft/s\\^2"):
        absorbed_power(signal(rec, name, inches=inches), rec.dt)


def test_absorbed_power_refused_for_other_not_acceleration(rec):
    with pytest.raises(InputError):
        absorbed_power(other_signal(rec, [(3, 1.0)], "z", "ft/s^2"), rec.dt)


# -- the menu (scripted) ----------------------------------------------------------------


def scripted(answers):
    it = iter(answers)

    def ask(prompt):
        try:
            return next(it)
        except StopIteration:
            raise EOFError from None

    return ask


def test_menu_session(rec, tmp_path):
    answers = [
        "wheel 9 spring deflection",      # no such wheel: re-asked
        "list",
        "wheel 1 spring deflection",
        "7", "x",                         # bad options: re-asked
        "1",                              # statistics
        "5",                              # absorbed power: refused, menu again
        "2", "3", "1",                    # PSD: bad answer, then table
        "4", "2", "0", "12", str(tmp_path / "h.png"),   # histogram plot, bins re-asked
        "3", str(tmp_path / "t.png"),
        "6", "",                          # CSV to the default name
        "0", "other", "", "W1 REL", "in", "4", "2", "9,12", "3.5,2", "3,-12",
        "1",
        "0", "cg vertical acceleration", "5",
        "-1",
    ]
    said: list[str] = []
    report = PrintReport(rec, tmp_path / "PRINT.txt")
    import os

    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        run_menu(rec, report, scripted(answers), said.append)
    finally:
        os.chdir(cwd)
    rejects = [s for s in said if s.startswith("  **")]
    # wheel 9, option 7, 'x', refused power, PSD '3', bins 0, no label, 4 items, item 3.5
    assert len(rejects) == 9, rejects
    assert any("refused" in s and "ft/s^2" in s for s in said)
    text = (tmp_path / "PRINT.txt").read_text()
    for want in ("VEHICLE IDENTIFICATION SYNTHETIC", "SIGNAL WHEEL 1 SPRING DEFLECTION",
                 "STATISTICS OF", "FREQUENCY RESOLUTION DF", "HISTOGRAM OF", "12 equal bins",
                 "SIGNAL W1 REL (in)", "12 x item 9 - 12 x item 3",
                 "ABSORBED POWER OF CG VERTICAL ACCELERATION"):
        assert want in text, want
    assert any("ITEM  18  Profile Height Beneath Wheel 3 (ft)" in s for s in said)
    for png in ("h.png", "t.png"):
        assert_png(tmp_path / png)
    csv = np.loadtxt(tmp_path / "wheel_1_spring_deflection_jounce.csv", delimiter=",",
                     skiprows=1)
    np.testing.assert_allclose(csv[:, 1], signal(rec, "wheel 1 spring deflection").values,
                               rtol=1e-9)


def test_menu_end_of_input(rec, tmp_path):
    report = PrintReport(rec, tmp_path / "P.txt")
    with pytest.raises(DialogueEnded):
        run_menu(rec, report, scripted(["pitch", "1"]), lambda s: None)
    assert "STATISTICS OF CG PITCH DISPLACEMENT" in (tmp_path / "P.txt").read_text()


# -- the CLI ----------------------------------------------------------------------------


def assert_png(path):
    """Rendered and not empty: a real PNG of some size whose pixels vary."""
    assert path.stat().st_size > 8000
    img = mpimg.imread(path)
    assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 300
    assert float(np.var(img[..., :3])) > 1e-3


def test_cli_non_interactive(real, tmp_path, capsys):
    p = {k: tmp_path / f"{k}.png" for k in ("time", "psd", "hist")}
    argv = ["analyze", real.path, "--signal", "wheel 1 spring deflection", "--inches",
            "--stats", "--psd", "--hist", "--plot", str(p["time"]), "--psd-plot", str(p["psd"]),
            "--hist-plot", str(p["hist"]), "--csv", str(tmp_path / "w1.csv"),
            "--print", str(tmp_path / "PRINT.txt")]
    assert cli.main(argv) == 0
    out = capsys.readouterr().out
    sig = signal(real, "wheel 1 spring deflection", inches=True)
    assert f"RMS     {statistics(sig)['rms']:.6g}" in out
    for png in p.values():
        assert_png(png)
    text = (tmp_path / "PRINT.txt").read_text()
    assert "FREQ (HZ)" in text and "HISTOGRAM OF WHEEL 1 SPRING DEFLECTION (JOUNCE +) (in)" in text
    assert "VEHICLE IDENTIFICATION M151A1 1/4 TON TRUCK" in text and "(ROUND6)" in text
    data = np.loadtxt(tmp_path / "w1.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(data[:, 0], real.t, atol=1e-6)
    np.testing.assert_allclose(data[:, 1], sig.values, rtol=1e-9, atol=1e-12)
    # The record stays loadable with plain NumPy.
    with np.load(real.path, allow_pickle=False) as f:
        assert f["record"].shape[1] == 14


def test_cli_absorbed_power_refusal_writes_nothing(real, tmp_path, capsys):
    prt = tmp_path / "PRINT.txt"
    rc = cli.main(["analyze", real.path, "--signal", "wheel 1 spring deflection",
                   "--absorbed-power", "--print", str(prt)])
    err = capsys.readouterr().err
    assert rc == 2 and "vertical acceleration in ft/s^2" in err and not prt.exists()


def test_cli_other(real, tmp_path, capsys):
    rc = cli.main(["analyze", real.path, "--other", "12*item9 - 12*item3", "--label", "rel",
                   "--units", "in", "--print", str(tmp_path / "P.txt")])
    assert rc == 0
    out = capsys.readouterr().out
    x = 12 * col(real, 9) - 12 * col(real, 3)
    assert f"MAXIMUM {np.max(x):.6g}" in out


def test_cli_menu_end_of_input(real, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr("sys.stdin", io.StringIO("wheel 1 position\n1\n"))
    rc = cli.main(["analyze", real.path, "--print", str(tmp_path / "P.txt")])
    err = capsys.readouterr().err
    assert rc == 1 and "input ended" in err and "Traceback" not in err
    assert "STATISTICS OF WHEEL 1 VERTICAL POSITION" in (tmp_path / "P.txt").read_text()


# -- issue 17: PRINT once, one RMS, option errors, about static ---------------------------


def test_table_then_plot_puts_each_table_into_print_once(rec, tmp_path):
    answers = ["cg vertical displacement",
               "4", "1", "", "4", "2", "", str(tmp_path / "h.png"),   # histogram table, plot
               "2", "1", "2", "2", str(tmp_path / "p.png"), "2", "1",  # PSD table, plot, table
               "-1"]
    report = PrintReport(rec, tmp_path / "PRINT.txt")
    run_menu(rec, report, scripted(answers), lambda s: None)
    text = (tmp_path / "PRINT.txt").read_text()
    # One histogram table (its column heading) and one PSD table, however often asked.
    assert text.count("FROM            TO    COUNT  PERCENT") == 1
    assert text.count("FREQ (HZ)") == 1
    assert "the table is listed above" in text
    assert f"PSD PLOT: {tmp_path / 'p.png'}" in text
    assert f"HISTOGRAM PLOT: {tmp_path / 'h.png'}" in text


def test_cli_plot_only_writes_no_table(real, tmp_path, capsys):
    pr = tmp_path / "PRINT.txt"
    assert cli.main(["analyze", real.path, "--signal", "cg vertical acceleration",
                     "--psd-plot", str(tmp_path / "p.png"), "--hist-plot",
                     str(tmp_path / "h.png"), "--print", str(pr)]) == 0
    text = pr.read_text()
    assert "FREQ (HZ)" not in text and "COUNT  PERCENT" not in text
    assert "FREQUENCY RESOLUTION DF" in text and "HISTOGRAM OF" in text


def test_psd_block_has_one_rms_equal_to_numpy(real):
    sig = signal(real, "cg vertical acceleration")
    x = col(real, 1)
    head = psd_lines(sig, real.dt, 25.0)[:7]
    rms_lines = [ln for ln in head if "RMS" in ln]
    assert len(rms_lines) == 1
    assert f"RMS {np.sqrt(np.mean(x * x)):.6g} ft/s^2" in rms_lines[0]
    assert f"standard deviation {np.std(x):.6g} ft/s^2" in " ".join(head)


def test_option_9_says_why():
    from ridejax.analyze_menu import MENU, _menu_option
    from ridejax.bcret import Reject

    with pytest.raises(Reject) as e:
        _menu_option("9")
    assert str(e.value).startswith("9 is not one of the options: answer -1 (stop)")
    assert "6 (CSV)" in str(e.value) and str(e.value) != MENU


def _hand_jeep_static_z_in():
    """The jeep's CG height at rest, inches, by hand (two wheels: statically determinate).

    Spring loads from statics (WS/2 = 1355 lb, wheels at 3.667 / -3.333 ft), deflections
    on the 1716 lb/ft segment, tires 8100 lb/ft under the spring load plus 102.5 lb.
    """
    x1, x2 = 3.667, -3.333
    f = np.array([1355 * (-x2) / (x1 - x2), 1355 * x1 / (x1 - x2)])
    w = -(f + 102.5) / 8100.0
    h = w - f / 1716.0
    th = np.arcsin((h[0] - h[1]) / (x1 - x2))
    return 12 * (h[0] - x1 * np.sin(th))


def test_displacement_statistics_absolute_and_about_static(real):
    z0 = _hand_jeep_static_z_in()
    assert -6.0 < z0 < -5.8  # the report's jeep sits ~5.9 in below the model's zero
    ab = signal(real, "cg vertical displacement in inches")
    assert ab.static_value == pytest.approx(z0, abs=1e-6)
    lines = stats_lines(ab)
    assert lines[1].startswith("  ABSOLUTE") and f"{ab.static_value:.6g} in" in lines[1]
    x = 12 * col(real, 3)
    assert f"  RMS     {np.sqrt(np.mean(x * x)):.6g}" in lines
    st = signal(real, "cg vertical displacement about static in inches")
    assert st.label == "CG VERTICAL DISPLACEMENT ABOUT STATIC" and st.about_static
    np.testing.assert_allclose(st.values, x - z0, atol=1e-6)
    lines = stats_lines(st)
    assert lines[1].startswith("  ABOUT STATIC")
    xs = x - st.static_value
    assert f"  RMS     {np.sqrt(np.mean(xs * xs)):.6g}" in lines
    assert f"  MEAN    {np.mean(xs):.6g}" in lines
    # A rate's statistics need no reference.
    assert not any("ABSOLUTE" in ln or "STATIC" in ln
                   for ln in stats_lines(signal(real, "cg vertical velocity")))


def test_cli_about_static(real, tmp_path, capsys):
    assert cli.main(["analyze", real.path, "--signal", "wheel 1 spring deflection",
                     "--inches", "--about-static", "--stats",
                     "--print", str(tmp_path / "P.txt")]) == 0
    out = capsys.readouterr().out
    assert "WHEEL 1 SPRING DEFLECTION (JOUNCE +) ABOUT STATIC" in out and "ABOUT STATIC:" in out


def test_cli_menu_piped_refused_answer_stops(real, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr("sys.stdin", io.StringIO("cg vertical acceleration\n9\n1\n-1\n"))
    rc = cli.main(["analyze", real.path, "--print", str(tmp_path / "P.txt")])
    err = capsys.readouterr().err
    assert rc == 2 and "standard input line 2" in err and "9 is not one of the options" in err
