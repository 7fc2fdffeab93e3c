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


FAULTY_MAP = """[controller]
thrust = ["F1", "F2", "F3", "F4"]
ref_attitude = []
ref_altitude = ""
ref_position = []
ref_position_valid = ""
ref_acceleration = []
ref_acceleration_valid = ""
ref_velocity = []
ref_velocity_valid = ""
estimate = []
parameters = []
parameters_valid = ""
command_wrench = []
command_attitude = []
command_saturated = ""
command_valid = ""
parameters_set = {{ fault = {fault} }}
"""


def faulty(tmp_path, fault):
    """faulty_fmu.py built by pythonfmu, and its mapping with `fault` set."""
    tool = pathlib.Path(sys.executable).parent / "pythonfmu"
    here = pathlib.Path(__file__).resolve().parent
    subprocess.run([str(tool), "build", "-f", str(here / "faulty_fmu.py"), "-d", str(tmp_path)],
                   check=True, capture_output=True)
    config = tmp_path / f"faulty{fault}.toml"
    config.write_text(FAULTY_MAP.format(fault=fault))
    return tmp_path / "Faulty.fmu", config


def test_a_controller_fmu_that_errs_or_answers_nan_mid_run_ends_it_naming_the_fmu_and_keeps_earlier_results(tmp_path):
    out = tmp_path / "out"
    good = subprocess.run([PIDA, "fly", "step", "--transport", "in-process", "--out", str(out)], capture_output=True)
    assert good.returncode == 0
    before = (out / "step.csv").read_bytes()
    for fault, says in [(1, "fmi2DoStep discarded the step at t = 0.5 s"), (2, "output `F3` = NaN at t = 0.5 s")]:
        fmu, config = faulty(tmp_path, fault)
        run = subprocess.run([PIDA, "fly", "step", "--controller-fmu", str(fmu), "--component-config", str(config),
                              "--transport", "in-process", "--out", str(out)], capture_output=True, text=True)
        assert run.returncode != 0
        assert "the controller failed at step 500" in run.stderr and "Faulty.fmu" in run.stderr, run.stderr
        assert says in run.stderr, run.stderr
        why = (out / "step.incomplete.txt").read_text()
        assert says in why, why
        # What flew before the failure is kept, marked incomplete, and the earlier complete CSV is untouched.
        assert len((out / "step.incomplete.csv").read_text().splitlines()) == 501
        assert (out / "step.csv").read_bytes() == before


def test_a_controller_fmu_hosted_by_the_run_that_hangs_is_bounded_by_the_timeout(tmp_path):
    """The FMU hosted by `pida fly` itself (in process, and as a peer of the one-process zenoh
    lockstep, where a local peer's step runs inside the coordinator's own put) never returns from
    fmi2DoStep at t = 0.5 s: after --timeout the run ends naming the FMU and the step, keeps the 500
    samples, leaves the earlier complete CSV alone, and the process exits though the FMU's thread is
    still inside the call."""
    out = tmp_path / "out"
    good = subprocess.run([PIDA, "fly", "step", "--transport", "in-process", "--out", str(out)], capture_output=True)
    assert good.returncode == 0
    before = (out / "step.csv").read_bytes()
    fmu, config = faulty(tmp_path, 3)
    for transport in ["in-process", "zenoh"]:
        run = subprocess.run([PIDA, "fly", "step", "--controller-fmu", str(fmu), "--component-config", str(config),
                              "--transport", transport, "--timeout", "2", "--out", str(out)],
                             capture_output=True, text=True, timeout=120)
        assert run.returncode != 0, (transport, run.stderr)
        says = "Faulty.fmu: step 500 (t = 0.5 s) did not return within 2s"
        assert says in run.stderr, (transport, run.stderr)
        assert len((out / "step.incomplete.csv").read_text().splitlines()) == 501, transport
        assert (out / "step.csv").read_bytes() == before, transport


def test_a_controller_fmu_that_hangs_is_bounded_by_the_coordinators_timeout(tmp_path):
    """The FMU served by `pida peer controller --fmu` in a process of its own never returns from
    fmi2DoStep at t = 0.5 s: the coordinator waits --timeout for u, ends the run naming the peer
    (and its FMU), and keeps the 500 samples."""
    import socket
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        ep = f"tcp/127.0.0.1:{s.getsockname()[1]}"
    fmu, config = faulty(tmp_path, 3)
    out = tmp_path / "out"
    bridge = subprocess.Popen([PIDA, "bridge", "step", "--run-id", "hang", "--listen", ep, "--timeout", "2",
                               "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    est = subprocess.Popen([PIDA, "peer", "estimator", "--run-id", "hang", "--connect", ep],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ctl = subprocess.Popen([PIDA, "peer", "controller", "--run-id", "hang", "--connect", ep, "--fmu", str(fmu),
                            "--component-config", str(config)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        text, _ = bridge.communicate(timeout=120)
    finally:
        for p in (est, ctl):
            p.kill()
            p.wait()
    assert bridge.returncode != 0, text
    assert "no u within 2s" in text and "Faulty.fmu" in text, text
    assert len((out / "step.incomplete.csv").read_text().splitlines()) == 501
