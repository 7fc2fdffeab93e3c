"""The `pida` package against the command line and against physics (run by scripts/test.sh)."""
import math
import os
import pathlib
import subprocess

import numpy as np
import pytest

import pida

ROOT = pathlib.Path(__file__).resolve().parents[2]
PIDA = os.environ.get("PIDA_BIN", str(ROOT / "target" / "release" / "pida"))


def cli_fly(tmp_path, *args):
    out = tmp_path / "cli"
    subprocess.run([PIDA, "fly", *args, "--transport", "in-process", "--out", str(out)],
                   check=True, capture_output=True)
    return out


@pytest.mark.parametrize("scenario,controller,estimator,stem", [
    ("step", None, "none", "step"),
    ("spiral-wind", "cascade", "ekf", "spiral-wind_cascade_ekf"),
])
def test_fly_writes_the_csv_of_pida_fly_byte_for_byte(tmp_path, scenario, controller, estimator, stem):
    args = [scenario, "--estimator", estimator] + (["--controller", controller] if controller else [])
    cli = cli_fly(tmp_path, *args)
    f = pida.fly(scenario, controller=controller, estimator=estimator)
    mine = tmp_path / "mine.csv"
    f.to_csv(mine)
    assert mine.read_bytes() == (cli / f"{stem}.csv").read_bytes()
    # The metrics are the CLI's metrics file's, but for the wall-clock timings.
    import json
    cli_metrics = json.loads((cli / f"{stem}_metrics.json").read_text())
    timing = [k for k in cli_metrics if "us_per" in k]
    strip = lambda m: {k: v for k, v in m.items() if k not in timing}
    assert strip(f.metrics) == strip(cli_metrics)


def test_the_columns_are_the_csvs_as_arrays(tmp_path):
    f = pida.fly("disturbance", seed=3)
    f.to_csv(tmp_path / "d.csv")
    lines = (tmp_path / "d.csv").read_text().splitlines()
    header = lines[0].split(",")
    assert f.columns == header
    assert len(f) == len(lines) - 1 == 10_001
    for name in ["t [s]", "true phi [rad]", "meas altitude [m]", "F4 [N]"]:
        col = header.index(name)
        expect = np.array([float(l.split(",")[col]) if l.split(",")[col] else math.nan for l in lines[1:]])
        np.testing.assert_array_equal(f[name], expect)
    # A missing value (no position reference in the open loop) is NaN, as the CSV's empty field.
    assert np.isnan(f["ref x [m]"]).all()
    assert set(f.samples) == set(header)
    with pytest.raises(KeyError, match="no column"):
        f["nope"]


def test_a_plant_falls_freely_and_holds_its_hover_trim():
    quiet = {"disturbance_std": 0.0, "noise_attitude": 0.0, "noise_rates": 0.0,
             "noise_altitude": 0.0, "noise_position": 0.0}
    p = pida.Plant(params=quiet)
    for _ in range(1000):
        p.step([p.hover_thrust] * 4)
    np.testing.assert_allclose(p.state, [0, 0, -50, 0, 0, 0, 0, 0, 0, 0, 0, 0], atol=1e-12)
    # No thrust: w = g t, z = z0 + g t^2 / 2 (NED, body = earth when level).
    p = pida.Plant(params=quiet)
    for _ in range(2000):
        p.step([0.0] * 4)
    assert p.time == pytest.approx(2.0, abs=1e-12)
    assert p.state[5] == pytest.approx(9.81 * 2.0, rel=1e-9)
    assert p.state[2] == pytest.approx(-50 + 0.5 * 9.81 * 4.0, rel=1e-9)


def test_a_snapshot_continues_bit_for_bit_and_the_airframe_is_used():
    p = pida.Plant(seed=7, airframe="hummingbird")
    assert p.params["mass"] == 0.5 and p.params["motor_time_constant"] == 0.005
    for k in range(500):
        p.step([p.hover_thrust + 0.01 * math.sin(k / 50)] * 4)
    snap = p.snapshot()
    a = [p.measure()]
    for _ in range(300):
        p.step([p.hover_thrust] * 4)
        a.append((p.state.tolist(), p.measure()))
    q = pida.Plant.restore(snap)
    b = [q.measure()]
    for _ in range(300):
        q.step([q.hover_thrust] * 4)
        b.append((q.state.tolist(), q.measure()))
    assert a == b
    assert q.state_of_charge < 1.0


def test_bad_arguments_raise_naming_what_is_wrong_and_change_nothing():
    with pytest.raises(ValueError, match="unknown scenario"):
        pida.fly("no-such-scenario")
    with pytest.raises(ValueError, match="unknown controller"):
        pida.fly("step", controller="nope")
    with pytest.raises(ValueError, match="transport"):
        pida.fly("step", transport="carrier-pigeon")
    with pytest.raises(ValueError, match="masss"):
        pida.Plant(params={"masss": 1.0})
    with pytest.raises(ValueError, match="mass"):
        pida.Plant(params={"mass": -1.0})
    p = pida.Plant()
    before = (p.state.tolist(), p.time)
    with pytest.raises(ValueError, match="4 values"):
        p.step([1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="not finite"):
        p.step([math.nan, 2.0, 2.0, 2.0])
    assert (p.state.tolist(), p.time) == before
    with pytest.raises(ValueError, match="12 values"):
        p.state = [0.0] * 5
    with pytest.raises(ValueError, match="not a plant snapshot"):
        pida.Plant.restore(b"garbage")
    assert "spiral-wind" in pida.scenarios()
