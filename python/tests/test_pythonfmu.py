"""A controller written in Python with pythonfmu (a real tool's FMI 2.0 CS FMU) hosted by our
coordinator as the controller, against the very same Python object in the in-process loop: the
spiral's CSV byte for byte, so its RMSE to the bit. pythonfmu's Linux binary is not linked to
libpython; the host loads it (fmu-host's `python` module, docs/fmi-components.md)."""
import json
import os
import pathlib
import subprocess
import sys

import pida

ROOT = pathlib.Path(__file__).resolve().parents[2]
PIDA = os.environ.get("PIDA_BIN", str(ROOT / "target" / "release" / "pida"))
EXAMPLE = ROOT / "examples" / "python" / "pythonfmu"
sys.path.insert(0, str(EXAMPLE))
from pd_controller import AIRFRAME, PD  # noqa: E402


def build(tmp_path):
    """`pythonfmu build` of the example: PidaPd.fmu."""
    tool = pathlib.Path(sys.executable).parent / "pythonfmu"
    subprocess.run([str(tool), "build", "-f", str(EXAMPLE / "pd_controller.py"), "-d", str(tmp_path)],
                   check=True, capture_output=True)
    fmu = tmp_path / "PidaPd.fmu"
    assert fmu.is_file()
    return fmu


def mapping(tmp_path, scenario):
    """The example's mapping with the run's airframe as the FMU's parameters (exact: repr)."""
    params = pida.setup(scenario)["params"]
    values = ", ".join(f"{n} = {params[n]!r}" for n in AIRFRAME)
    path = tmp_path / "map.toml"
    path.write_text((EXAMPLE / "pd_map.toml").read_text() + f"parameters_set = {{ {values} }}\n")
    return path


def test_a_pythonfmu_controller_flies_the_spiral_as_the_same_object_in_process(tmp_path):
    fmu, ref = build(tmp_path), tmp_path / "object.csv"
    here = pida.fly("spiral", controller=PD(), estimator="ekf")
    here.to_csv(ref)
    config = mapping(tmp_path, "spiral")
    for transport in ["in-process", "zenoh"]:
        out = tmp_path / transport
        run = subprocess.run([PIDA, "fly", "spiral", "--estimator", "ekf", "--controller-fmu", str(fmu),
                              "--component-config", str(config), "--transport", transport, "--out", str(out)],
                             capture_output=True, text=True)
        assert run.returncode == 0, run.stderr
        assert (out / "spiral_ekf.csv").read_bytes() == ref.read_bytes(), transport
        rmse = json.loads((out / "spiral_ekf_metrics.json").read_text())["position_rmse"]
        assert abs(rmse - here.metrics["position_rmse"]) <= 1e-9, (rmse, here.metrics["position_rmse"])


def test_a_mapping_that_names_a_variable_the_pythonfmu_fmu_lacks_is_refused_naming_it(tmp_path):
    fmu = build(tmp_path)
    config = tmp_path / "bad.toml"
    config.write_text((EXAMPLE / "pd_map.toml").read_text().replace('"ref_psi"', '"ref_yaw"'))
    run = subprocess.run([PIDA, "fly", "spiral", "--controller-fmu", str(fmu), "--component-config", str(config),
                          "--transport", "in-process", "--out", str(tmp_path / "out")], capture_output=True, text=True)
    assert run.returncode != 0
    assert "no variable `ref_yaw`" in run.stderr and "PidaPd.fmu" in run.stderr, run.stderr
