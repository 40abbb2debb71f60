"""The rig exported as an FMI 2.0 co-simulation FMU (``heli-mj export-fmu``).

The FMU is built with the command line, loaded with fmpy and driven by a PD on elevation
and pitch written here, at 1 ms; the trajectory must be heli-mj's own closed loop of the
same rig with the same PD as a Python controller (``simulate``, an ideal sensor chain)
to 1e-12, state by state, on both plants. Both sides step the same plant code, so this
is a plumbing test of the FMU's interface (units, time, held inputs, initial state), not
of the plant's physics (that is tests/test_plants*.py's).

Each FMU is loaded in a Python process of its own (:func:`in_a_fresh_process`):
pythonfmu 0.7's library does not survive a second instance of a slave module in one
process (freeing the first leaves the module emptied in ``sys.modules``; the next
instantiation fails with "module has no attribute 'HeliMjRig'"). docs/controllers.md
says so for users.
"""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pytest

pytest.importorskip("pythonfmu")
fmpy = pytest.importorskip("fmpy")

from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi2 import FMU2Slave  # noqa: E402

from heli_mj.cli import main  # noqa: E402

TS = 1e-3  # s, the control period of the PD and of the FMU
X0 = (-0.25, 0.1, 0.05)  # rad: elevation, pitch, travel
STATE = ("elevation", "pitch", "elevation_rate", "pitch_rate", "travel", "travel_rate")
MEASURED = ("elevation_measured", "pitch_measured", "travel_measured")


def pd(t: float, x: np.ndarray) -> np.ndarray:
    """A PD on elevation (to 0, with a feed-forward) and pitch (to 0): [v_front, v_back] V."""
    v_sum = 6.0 - 40.0 * x[0] - 15.0 * x[2]
    v_diff = -8.0 * x[1] - 1.5 * x[3]
    return np.array([0.5 * (v_sum + v_diff), 0.5 * (v_sum - v_diff)])


class PD:
    """:func:`pd` as a heli-mj controller (the public interface)."""

    Ts = TS

    def reset(self) -> None:
        pass

    def step(self, t: float, y: np.ndarray, r: np.ndarray) -> np.ndarray:
        return pd(t, y)


class RigFMU:
    """An exported FMU opened with fmpy, its variables by name."""

    def __init__(self, path: Path, tmp: Path, **params: float | str) -> None:
        self.md = fmpy.read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.fmu = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=fmpy.extract(str(path), str(tmp / "unzipped")),
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName="rig",
        )
        self.fmu.instantiate(loggingOn=True)
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        for name, value in params.items():
            if isinstance(value, str):
                self.fmu.setString([self.vr[name]], [value])
            else:
                self.fmu.setReal([self.vr[name]], [value])
        self.fmu.exitInitializationMode()

    def state(self) -> np.ndarray:
        """The six states, then the three encoder readings."""
        return np.array(self.fmu.getReal([self.vr[n] for n in STATE + MEASURED]))

    def step(self, t: float, h: float, v: np.ndarray) -> None:
        self.fmu.setReal([self.vr["v_front"], self.vr["v_back"]], [float(v[0]), float(v[1])])
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()


def export(tmp_path: Path, *args: str) -> Path:
    out = tmp_path / "rig.fmu"
    assert main(["export-fmu", *args, "--dt-control", str(TS), "--out", str(out)]) == 0
    return out


def drive(path: Path, tmp: Path, periods: int) -> np.ndarray:
    """The FMU under :func:`pd` for ``periods`` periods: the states x_0 .. x_N (then
    the encoder readings)."""
    rig = RigFMU(path, tmp, elevation_0=X0[0], pitch_0=X0[1], travel_0=X0[2])
    xs = [rig.state()]
    for k in range(periods):
        rig.step(k * TS, TS, pd(k * TS, xs[-1]))
        xs.append(rig.state())
    rig.close()
    return np.array(xs)


def bad_steps(path: Path, tmp: Path) -> list[str]:
    """After a step of 5 periods, one of 2.5 periods and one from a time that is not the
    rig's: what fmpy raises for each (the FMU's log lines go to stdout)."""
    rig = RigFMU(path, tmp)
    rig.step(0.0, 5 * TS, np.zeros(2))  # whole periods: fine
    raised = []
    for t, h in ((5 * TS, 2.5 * TS), (7 * TS, TS)):
        try:
            rig.step(t, h, np.zeros(2))
            raised.append("accepted")
        except FMICallException as exc:
            raised.append(str(exc))
    rig.step(5 * TS, TS, np.zeros(2))  # the rig's own time: fine again
    rig.close()
    return raised


def in_a_fresh_process(call: str, tmp: Path) -> subprocess.CompletedProcess:
    """``call`` (an expression of this module's names, ``tmp``) run in a new Python.

    The process ends with ``os._exit`` once the result is written: one such process
    in about twenty crashed in the interpreter's finalisation ("corrupted double-linked
    list", after the FMU was freed and the result saved), pythonfmu 0.7's library
    releasing the slave once too often, as its emptied module suggests.
    """
    code = (
        "import os, sys, pathlib, numpy as np; sys.path.insert(0, sys.argv[1]); "
        "from test_rig_fmu import *; tmp = pathlib.Path(sys.argv[2]); "
        f"result = {call}; sys.stdout.flush(); os._exit(0)"
    )
    proc = subprocess.run(
        [sys.executable, "-X", "faulthandler", "-c", code, str(Path(__file__).parent), str(tmp)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc


def heli_mj_trajectory(plant_name: str, periods: int, rig: str = "paper") -> np.ndarray:
    """heli-mj's own closed loop of the rig with :class:`PD`: the states x_0 .. x_N."""
    from heli_mj.export.rig_slave import build_plant
    from heli_mj.loop.simulate import simulate
    from heli_mj.sensing.chain import SensorChain
    from heli_mj_controllers.faults import Scenario

    plant = build_plant(rig, plant_name, TS, 1.0, None)
    x0 = np.array([X0[0], X0[1], 0.0, 0.0, X0[2], 0.0])
    traj = simulate(
        plant,
        PD(),
        Scenario("healthy", (), "no faults"),
        x0,
        periods * TS,
        sensor=SensorChain(noise_std=0.0, filter_hz=0.0),
    )
    assert traj.x.shape[0] == periods
    return np.vstack([traj.x, traj.x_final])


@pytest.mark.parametrize("plant", ["analytic", "mujoco"])
def test_fmu_under_a_pd_is_heli_mjs_own_closed_loop(tmp_path, plant):
    periods = 1500  # 1.5 s
    path = export(tmp_path, "--plant", plant)
    call = f"np.save(tmp / 'fmu.npy', drive(pathlib.Path({str(path)!r}), tmp, {periods}))"
    in_a_fresh_process(call, tmp_path)
    fmu = np.load(tmp_path / "fmu.npy")
    ours = heli_mj_trajectory(plant, periods)
    assert abs(fmu[-1, 0] - fmu[0, 0]) > 0.1  # the loop moves the rig (0.35 rad)
    np.testing.assert_allclose(fmu[:, :6], ours, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(fmu[:, 6:], fmu[:, [0, 1, 4]])  # the paper: no encoders


def test_a_rig_file_travels_inside_the_fmu(tmp_path):
    """--rig FILE: the file is copied into the FMU (the FMU runs with the original gone)."""
    source = Path(__file__).parents[1] / "examples" / "rigs" / "trento.toml"
    rig = tmp_path / "gone" / "myrig.toml"
    rig.parent.mkdir()
    rig.write_text(source.read_text())
    path = export(tmp_path, "--plant", "analytic", "--rig", str(rig))
    rig.unlink()
    periods = 300
    call = f"np.save(tmp / 'fmu.npy', drive(pathlib.Path({str(path)!r}), tmp, {periods}))"
    in_a_fresh_process(call, tmp_path)
    with zipfile.ZipFile(path) as z:
        assert z.read("resources/myrig.toml").decode() == source.read_text()
    fmu = np.load(tmp_path / "fmu.npy")
    q = 2 * np.pi / 4189  # the trento rig's encoders, counts per revolution (docs/rigs.md)
    np.testing.assert_allclose(fmu[:, 6:], np.floor(fmu[:, [0, 1, 4]] / q) * q, rtol=0, atol=1e-15)
    assert np.abs(fmu[:, 6:] - fmu[:, [0, 1, 4]]).max() > q / 10  # the readings are steps
    np.testing.assert_allclose(
        fmu[:, :6],
        heli_mj_trajectory("analytic", periods, rig=str(source)),
        rtol=0,
        atol=1e-12,
    )


def test_model_description_names_units_and_the_period(tmp_path):
    path = export(tmp_path, "--plant", "analytic")
    with zipfile.ZipFile(path) as z:
        root = ElementTree.fromstring(z.read("modelDescription.xml"))
    units = {
        v.get("name"): (v.get("causality"), v.find("Real").get("unit"))
        for v in root.iter("ScalarVariable")
        if v.find("Real") is not None
    }
    assert units["v_front"] == units["v_back"] == ("input", "V")
    for name in ("elevation", "pitch", "travel"):
        assert units[name] == ("output", "rad")
        assert units[f"{name}_rate"] == ("output", "rad/s")
    assert units["dt_control"] == ("parameter", "s")
    assert {u.get("name") for u in root.iter("Unit")} == {"V", "rad", "rad/s", "s"}
    assert float(root.find("DefaultExperiment").get("stepSize")) == TS
    assert all(v.get("description") for v in root.iter("ScalarVariable"))
    cosim = root.find("CoSimulation")
    assert cosim.get("canBeInstantiatedOnlyOncePerProcess") == "true"  # pythonfmu 0.7


def test_a_step_of_no_whole_periods_or_off_the_rigs_time_is_refused(tmp_path):
    path = export(tmp_path, "--plant", "analytic")
    proc = in_a_fresh_process(f"print(bad_steps(pathlib.Path({str(path)!r}), tmp))", tmp_path)
    assert proc.stdout.count("fmi2DoStep failed with status 2 (discard)") == 2
    assert "a step of 0.0025 s is not a whole number of control periods of 0.001 s" in (proc.stdout)
    assert "communication point 0.007 s is not the rig's time 0.005 s" in proc.stdout


def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys):
    out = tmp_path / "rig.fmu"
    assert main(["export-fmu", "--rig", "no-such-rig", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "unknown rig 'no-such-rig'" in err and err.count("\n") == 1
    assert not out.exists()
    assert main(["export-fmu", "--plant", "analytic", "--out", str(out)]) == 0
    before = out.read_bytes()
    capsys.readouterr()
    assert main(["export-fmu", "--plant", "analytic", "--out", str(out)]) == 2
    assert "exists" in capsys.readouterr().err
    assert out.read_bytes() == before
    assert main(["export-fmu", "--plant", "analytic", "--replace", "--out", str(out)]) == 0
    assert main(["export-fmu", "--out", str(tmp_path / "rig.zip")]) == 2
    assert ".fmu" in capsys.readouterr().err
