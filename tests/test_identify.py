"""``heli-mj identify``: recovery of planted parameters, the CTU curve, bad data, Ctrl-C.

The truths here are not produced by the identification code:

* **recovery**: experiments are recorded by stepping a plant (built as a run builds it,
  :func:`heli_mj.jobs.experiment.make_plant`) with parameters perturbed by 10-30 % that
  the fit is not told, through the measurement chain's own quantisation and noise
  (:meth:`heli_mj.sensing.chain.SensorChain.measure`, encoders of 4096/4096/8192 counts,
  noise 1 mrad); the fit starts from the preset's nominal values and must land on the
  planted ones.
* **real data**: the CTU rig's measured static curve (``tests/data/ctu-static-thrust.csv``,
  from the public repository obrusvit/quanser-3dof-heli) and the benchmark's Table I map.
* **closed forms**: the C1 conditions of the piecewise map and its normalisation.

Tolerances. White noise of 1 mrad on ~1000-2000 samples gives Jacobian intervals of about
0.05 % on these experiments; the encoders add an error that is *not* white: a resting
angle reads a constant up to one count (1.5 mrad) off, against excursions of 0.1-0.3 rad,
i.e. a bias of order q / (2 A) ~ 0.5 %. The stated tolerance is 1 % on each parameter (the
start is 10-30 % off, so 1 % is a 10-30 fold reduction), and the validation RMS of
elevation and pitch within 1.5 times the noise floor ``sqrt(sigma^2 + q^2 / 12)``. Travel
gets 2.5 times its floor: it is driven by ``sin(pitch)`` times the thrust, so the start
pitch, which the replay can know only to within a pitch count (0.6 mrad here), tilts the
thrust and makes travel drift by about 0.1 deg over the experiment (the benchmark names
the same cause for its travel errors).
"""

from __future__ import annotations

import math
import os
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from heli_mj.cli import main
from heli_mj.identify.data import load_steady
from heli_mj.identify.job import IdentifyRequest, identify
from heli_mj.identify.static_fit import fit_static
from heli_mj.identify.thrust_map import BENCHMARK, PiecewiseThrustMap, scaled_thrust
from heli_mj.plants.presets import PRESETS, get_preset

ROOT = Path(__file__).resolve().parent.parent
CTU = ROOT / "tests" / "data" / "ctu-static-thrust.csv"
COUNTS = (4096, 4096, 8192)
NOISE = 1e-3
ENV = dict(os.environ, PYTHONUNBUFFERED="1", MUJOCO_GL="egl")


def floor_deg(counts: int) -> float:
    q = 2 * math.pi / counts
    return math.degrees(math.sqrt(NOISE**2 + q * q / 12))


# -- recording experiments on a plant with hidden parameters --------------------------------


def profile(n: int, dt: float, kind: str) -> np.ndarray:
    """Voltages [front, back]: a collective step (elevation) and a differential doublet
    (pitch), the experiments of docs/identify.md."""
    t = np.arange(n) * dt
    v = np.zeros((n, 2))
    if kind == "ident":
        v[(t >= 0.5) & (t < 2.0)] += 1.0
        d = ((t >= 2.5) & (t < 2.8)).astype(float) - ((t >= 2.8) & (t < 3.1))
    else:  # validation: other amplitudes and timing
        v[(t >= 0.3) & (t < 1.2)] += 1.5
        v[(t >= 1.2) & (t < 2.2)] += 0.5
        d = 0.5 * (((t >= 2.4) & (t < 2.8)).astype(float) - ((t >= 2.8) & (t < 3.2)))
    v[:, 0] += d
    v[:, 1] -= d
    return v


def record(
    path: Path,
    plant: str,
    truth: dict,
    mismatch: dict,
    kind: str,
    dt: float,
    duration: float,
    seed: int,
) -> Path:
    """Step the plant of a run with the hidden ``truth`` and write what the encoders read."""
    from heli_mj.jobs.experiment import make_plant
    from heli_mj.sensing.chain import SensorChain
    from heli_mj.settings import RunConfig

    step = dt / math.ceil(dt / (1e-3 if plant == "analytic" else 5e-4) - 1e-9)
    cfg = RunConfig.from_dict(
        {
            "plant": plant,
            "dt_control": dt,
            "dt_plant": step,
            "disturbance_scale": 0.0,
            "plant_params": truth,
            "mismatch": mismatch,
        }
    )
    pl = make_plant(cfg, cfg.plant_heli_params())
    n = int(round(duration / dt)) + 1
    v = profile(n, dt, kind)
    pl.reset(np.array([0.0007, 0.0004, 0.0, 0.0, 0.0003, 0.0]))  # at rest, off the grid
    x = np.empty((n, 6))
    for k in range(n):
        x[k] = pl.state()
        pl.step(k * dt, v[k])
    y = SensorChain(noise_std=NOISE, filter_hz=0.0, encoder_counts=COUNTS).measure(x, dt, seed)
    t = np.arange(n) * dt
    table = np.column_stack([t, v, np.degrees(y[:, [0, 1, 4]])])
    with open(path, "w") as f:
        f.write("# recorded on a simulated rig with hidden parameters (tests/test_identify.py)\n")
        f.write("t_s,v_front_V,v_back_V,elevation_deg,pitch_deg,travel_deg\n")
        np.savetxt(f, table, delimiter=",", fmt="%.9g")
    return path


def check_validation(res) -> None:
    """Validation RMS against the noise floor (factors of the module docstring)."""
    val = [r for s, _, r in res.info["rms_rows"] if s == "validation"][0]
    for i, (counts, factor) in enumerate(zip(COUNTS, (1.5, 1.5, 2.5), strict=True)):
        assert val[i] < factor * floor_deg(counts), (i, val, floor_deg(counts))


ANALYTIC_TRUTH = {"K_f": 0.6, "J_eps": 0.8, "J_p": 0.042}  # +20 %, -12 %, +15 % of Table 2


@pytest.fixture(scope="module")
def analytic_data(tmp_path_factory):
    d = tmp_path_factory.mktemp("analytic")
    return (
        record(d / "ident.csv", "analytic", ANALYTIC_TRUTH, {}, "ident", 2e-3, 4.0, 1),
        record(d / "valid.csv", "analytic", ANALYTIC_TRUTH, {}, "valid", 2e-3, 4.0, 2),
    )


def test_recovery_analytic(analytic_data, tmp_path):
    ident, valid = analytic_data
    res = identify(
        IdentifyRequest(
            out=tmp_path / "fit",
            identification=(ident,),
            validation=(valid,),
            fit=("K_f", "J_eps", "J_p"),
            plant="analytic",
            encoder_counts=COUNTS,
            global_budget=24,
            name="recovered",
        )
    )
    assert not res.interrupted
    got = {p["name"]: p for p in res.info["parameters"]}
    for name, truth in ANALYTIC_TRUTH.items():
        p = got[name]
        assert abs(p["value"] / truth - 1) < 0.01, (name, p["value"], truth)
        lo, hi = p["interval"]
        assert (hi - lo) / 2 < 0.01 * truth, (name, p["interval"])  # well determined
    check_validation(res)
    text = res.files["rig"].read_text()
    import tomllib

    rig = tomllib.loads(text)
    assert rig["name"] == "recovered" and rig["base"] == "paper"
    assert set(rig["set"]) == set(ANALYTIC_TRUTH)
    # what --rig FILE will apply: every [set] entry is a valid --set of a run
    from heli_mj.cli.run_config import parse_sets
    from heli_mj.settings import RunConfig

    params, mismatch = parse_sets([f"{k}={v!r}" for k, v in rig["set"].items()])
    cfg = RunConfig.from_dict({"plant": "mujoco", "plant_params": params, "mismatch": mismatch})
    assert cfg.plant_heli_params().K_f == pytest.approx(rig["set"]["K_f"], rel=1e-12)
    # and the file itself runs as --rig FILE: its plant is the fitted one
    from heli_mj.jobs.experiment import run_experiment

    exp = run_experiment(RunConfig(plant="analytic", rig=str(res.files["rig"]), duration=0.2))
    assert exp.trajectory.n == 200
    assert exp.config.plant_heli_params().K_f == pytest.approx(rig["set"]["K_f"], rel=1e-12)
    assert exp.config.plant_heli_params().J_p == pytest.approx(rig["set"]["J_p"], rel=1e-12)
    assert text.startswith("# heli-mj rig file (docs/rigs.md)\n")
    assert "95 % interval" in text
    assert (tmp_path / "fit" / "overlay.png").stat().st_size > 1000
    assert "| validation |" in res.files["report"].read_text()
    # the floor the report estimates from the data alone: the planted noise (1 mrad), to
    # 15 % (quantisation adds to it where the angle moves)
    for _, floor in res.info["floors"]:
        for f in floor:
            assert f == pytest.approx(math.degrees(NOISE), rel=0.15), floor


MUJOCO_TRUTH = {"K_f": 0.58, "J_p": 0.0437}  # +16 %, +20 %
MUJOCO_MISMATCH = {"elev_damping": 0.04}  # none in the preset: the fit starts at 0


def test_recovery_mujoco(tmp_path):
    """The MuJoCo rig, 4 s at 200 Hz; a hinge damping the preset lacks is found too.

    The damping is judged against its own Jacobian interval (5 sigma plus the 1 % of the
    module docstring of its size): damping of 0.04 N m s/rad moves the elevation little,
    so its interval is wide compared with the gains'.
    """
    ident = record(
        tmp_path / "ident.csv", "mujoco", MUJOCO_TRUTH, MUJOCO_MISMATCH, "ident", 5e-3, 4.0, 3
    )
    valid = record(
        tmp_path / "valid.csv", "mujoco", MUJOCO_TRUTH, MUJOCO_MISMATCH, "valid", 5e-3, 4.0, 4
    )
    res = identify(
        IdentifyRequest(
            out=tmp_path / "fit",
            identification=(ident,),
            validation=(valid,),
            fit=("K_f", "J_p", "elev_damping"),
            plant="mujoco",
            encoder_counts=COUNTS,
            max_evaluations=60,
        )
    )
    got = {p["name"]: p for p in res.info["parameters"]}
    for name, truth in MUJOCO_TRUTH.items():
        assert abs(got[name]["value"] / truth - 1) < 0.01, (name, got[name], truth)
    d = got["elev_damping"]
    half = (d["interval"][1] - d["interval"][0]) / 2
    assert abs(d["value"] - 0.04) < 5 * half / 1.96 + 0.01 * 0.04, d
    check_validation(res)


# -- the static thrust curve -------------------------------------------------------------------


def test_thrust_map_closed_forms():
    """C1 at the thresholds (value and slope), p2 = 2 p1 v_t, p3 = -p1 v_t^2, and the
    benchmark's Table I p2, p3 and its normalisation f(10 V) = 1."""
    m = PiecewiseThrustMap(-0.02, -1.5, 0.03, 2.5)
    for vt in (m.v_sn, m.v_sp):
        h = 1e-6
        left, right = m(vt - h), m(vt + h)
        assert abs(left - right) < 1e-6 * 2 * h / h  # a jump would be of order 1e-2
        slope_l = (m(vt) - m(vt - h)) / h
        slope_r = (m(vt + h) - m(vt)) / h
        assert abs(slope_l - slope_r) < 1e-4  # a kink would be of order p1 v_t ~ 0.05
    d = BENCHMARK.to_dict()
    assert d["p2-"] == pytest.approx(0.0241083, abs=2e-7)
    assert d["p3-"] == pytest.approx(0.0120542, abs=1e-7)
    assert d["p2+"] == pytest.approx(0.111111, abs=1e-6)
    assert d["p3+"] == pytest.approx(-0.111111, abs=1e-6)
    assert float(BENCHMARK(10.0)) == pytest.approx(1.0, abs=1e-5)
    assert float(scaled_thrust(0.0, -1, -1, 1, 1)) == 0.0


def test_static_fit_recovers_a_planted_map():
    """Points drawn from a known map (with 1e-4 noise) give its parameters back."""
    truth = PiecewiseThrustMap(-0.001, -6.0, 0.002, 12.0)
    v = np.linspace(-20, 20, 81)
    rng = np.random.default_rng(0)
    eps = np.arcsin(truth(v) + 1e-4 * rng.standard_normal(v.shape))
    from heli_mj.identify.data import SteadyPoints

    fit = fit_static(SteadyPoints("planted", v, eps))
    assert fit.map.p1_pos == pytest.approx(0.002, rel=0.02)
    assert fit.map.v_sp == pytest.approx(12.0, rel=0.03)
    assert fit.map.p1_neg == pytest.approx(-0.001, rel=0.03)
    assert fit.map.v_sn == pytest.approx(-6.0, rel=0.05)
    assert fit.rms_sin < 1.5e-4


def test_static_fit_ctu_curve():
    """The CTU rig's measured curve (61 points). Its fit, next to the benchmark's map
    (Table I, normalised to 1 at 10 V): the CTU rig stays quadratic far longer (thresholds
    about -10.4 V and +18.8 V of total voltage against -1 V and +2 V) and reaches only
    0.131 of sin(eps) at 10 V, where the benchmark's rig reaches the normalised 1 (about
    sin(eps) = 0.2-0.3 on that rig, whose Table I does not give the scale). Residual
    0.0082 in sin(eps), 0.50 deg in elevation: the measured curve bends up above 18 V
    (0.405 at 18 V, 0.54 at 20 V), which no line beyond a threshold follows."""
    fit = fit_static(load_steady(CTU))
    assert fit.n_points == 61
    assert fit.rms_sin == pytest.approx(0.00818, abs=2e-4)
    assert fit.rms_deg == pytest.approx(0.500, abs=0.02)
    assert fit.map.v_sp == pytest.approx(18.8, abs=0.3)
    assert fit.map.v_sn == pytest.approx(-10.4, abs=0.3)
    assert fit.normalisation == pytest.approx(0.1307, abs=0.002)
    assert fit.normalised.p1_pos == pytest.approx(0.01, rel=1e-6)  # v_sp > 10: p1+ 10^2 = 1
    # the benchmark's map through the CTU points, scaled at its best: far worse
    y = np.sin(load_steady(CTU).eps)
    b = BENCHMARK(load_steady(CTU).v_s)
    k = float(b @ y / (b @ b))
    assert np.sqrt(np.mean((k * b - y) ** 2)) > 3 * fit.rms_sin


def test_static_cli(tmp_path):
    out = tmp_path / "static"
    assert main(["identify", "--steady", str(CTU), "--out", str(out)]) == 0
    text = (out / "report.md").read_text()
    assert "| v_sp |" in text and "benchmark" in text


def test_static_fit_writes_the_maps_shape_into_a_rig_file_that_runs(tmp_path):
    """The steady points alone give a rig file: the base rig with the fitted map's knees
    and reverse ratio in [set] (per motor: half the total-voltage thresholds, and
    p2- / p2+, written out here from the fit), which ``--rig FILE`` runs; its K_f stays
    the base rig's (the slope is in sin(eps) units)."""
    out = tmp_path / "static"
    assert main(["identify", "--steady", str(CTU), "--rig", "quanser", "--out", str(out)]) == 0
    rig = get_preset(str(out / "rig.toml"))
    fit = fit_static(load_steady(CTU)).map
    effects = dict(rig.effects)
    assert effects["thrust_knee_V"] == pytest.approx(fit.v_sp / 2, rel=1e-12)
    assert effects["thrust_knee_reverse_V"] == pytest.approx(-fit.v_sn / 2, rel=1e-12)
    assert effects["thrust_reverse_ratio"] == pytest.approx(fit.p2_neg / fit.p2_pos, rel=1e-12)
    assert rig.params.K_f == PRESETS["quanser"].params.K_f
    run = tmp_path / "run"
    args = ["run", "--rig", str(out / "rig.toml"), "--gains", "corrected-quanser"]
    args += ["--duration", "0.5", "--no-video", "--no-mcap", "--no-plots", "--no-overlay-run"]
    assert main([*args, "--out", str(run)]) == 0


# -- bad data: one line naming the file, exit 2 ----------------------------------------------


GOOD = "t_s,v_front_V,v_back_V,elevation_rad,pitch_rad\n" + "".join(
    f"{k * 0.01:.2f},0,0,0,0\n" for k in range(200)
)


def _bad(
    tmp_path, capsys, text: str | None, extra: list[str] | None = None, name: str = "bad.csv"
) -> str:
    path = tmp_path / name
    if text is not None:
        path.write_text(text)
    rc = main(["identify", str(path), "--fit", "K_f", "--out", str(tmp_path / "o"), *(extra or [])])
    err = capsys.readouterr().err.strip()
    assert rc == 2, err
    assert len(err.split("\n")) == 1 and "Traceback" not in err, err  # (\r: the bar)
    assert not (tmp_path / "o").exists()
    return err


@pytest.mark.parametrize(
    "case,edit,expect",
    [
        ("nan", lambda s: s.replace("1.00,0,0,0,0", "1.00,0,nan,0,0"), "line 102: v_back_V is nan"),
        ("time", lambda s: s.replace("1.00,0,0", "0.50,0,0"), "time is not increasing"),
        ("short", lambda s: "\n".join(s.splitlines()[:20]) + "\n", "too short"),
        ("column", lambda s: s.replace("pitch_rad", "roll_rad"), "missing column pitch"),
        ("unit", lambda s: s.replace("elevation_rad", "elevation"), "not declared"),
        (
            "declared",
            lambda s: "# units: angle=grad\n" + s.replace("elevation_rad", "elevation"),
            "unknown angle unit 'grad'",
        ),
        ("text", lambda s: s.replace("1.00,0,0,0,0", "1.00,0,x,0,0"), "'x' is not a number"),
        ("uneven", lambda s: s.replace("1.00,", "1.003,"), "not uniformly sampled"),
        ("twice", lambda s: "# units: angle=deg\n" + s, "column elevation_rad says angle in rad"),
    ],
)
def test_bad_data(tmp_path, capsys, case, edit, expect):
    err = _bad(tmp_path, capsys, edit(GOOD))
    assert "bad.csv" in err and expect in err, err


def test_bad_names_and_missing_file(tmp_path, capsys):
    err = _bad(tmp_path, capsys, GOOD, ["--fit", "K_ff"])
    assert "unknown name" in err and "K_ff" in err
    err = _bad(tmp_path, capsys, GOOD, ["--bounds", "K_f=0.8:0.3"])
    assert "LO < HI" in err
    err = _bad(tmp_path, capsys, GOOD, ["--fit", "elev_damping"])
    assert "mujoco" in err
    err = _bad(tmp_path, capsys, GOOD, ["--set", "J_p=-1"])
    assert "J_p" in err and "must be > 0" in err
    err = _bad(tmp_path, capsys, GOOD, ["--rig", "quanser", "--set", "J_eps=1"])
    assert "J_eps" in err and "follows from its masses" in err
    err = _bad(tmp_path, capsys, GOOD, ["--set", "elev_damping=0.1"])
    assert "--plant mujoco" in err
    err = _bad(tmp_path, capsys, None, name="absent.csv")
    assert "absent.csv" in err and "not found" in err


def test_not_identifiable(analytic_data, tmp_path, capsys):
    """u_max never acts (no saturation): a zero column. m_h and g enter eq. (1) only as
    their product: a dependent pair. Each is refused before the fit, naming the file."""
    ident, _ = analytic_data
    for names, expect in (
        ("K_f,u_max", "u_max is not identifiable"),
        ("m_h,g", "is not identifiable from the data: it trades off"),
    ):
        rc = main(["identify", str(ident), "--fit", names, "--out", str(tmp_path / "o")])
        err = capsys.readouterr().err.strip()
        assert rc == 2 and expect in err and "ident.csv" in err, err
        assert len(err.split("\n")) == 1
        assert not (tmp_path / "o").exists()


# -- Ctrl-C ---------------------------------------------------------------------------------


@pytest.mark.slow
def test_sigint_keeps_the_best_fit(analytic_data, tmp_path):
    """SIGINT mid-fit: no file under a final name before it, then exit 130 and the best
    fit so far written, marked interrupted, with nothing left under a temporary name."""
    ident, _ = analytic_data
    out = tmp_path / "fit"
    # stderr on a terminal, so the progress bar (what the test watches for) is drawn: a
    # stderr that is not a terminal gets no bar (cli.progress.LazyBar)
    import fcntl
    import pty
    import struct
    import termios

    master, slave = pty.openpty()
    # 24 x 80: a terminal of no size makes tqdm draw a bar of no width
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 80, 0, 0))
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "heli_mj.cli",
            "identify",
            str(ident),
            "--fit",
            "K_f,J_eps,J_p",
            "--global-budget",
            "100000",
            "--plant",
            "mujoco",  # slower rollouts: CMA-ES is still going
            "--encoder-counts",
            "4096,4096,8192",
            "--out",
            str(out),
        ],
        stdout=subprocess.PIPE,
        stderr=slave,
        env=ENV,
    )
    os.close(slave)

    def read() -> bytes:
        got = b""
        while select.select([master], [], [], 0)[0]:
            try:
                chunk = os.read(master, 65536)
            except OSError:  # the child closed its end
                break
            if not chunk:
                break
            got += chunk
        return got

    try:
        end = time.monotonic() + 120
        seen = b""
        while b"identify: cma" not in seen and time.monotonic() < end:
            seen += read()
            if proc.poll() is not None:
                break
            time.sleep(0.02)
        assert b"identify: cma" in seen, seen  # the global search has begun
        time.sleep(0.1)
        assert not out.exists() or not list(out.iterdir())
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=60)
        err = (seen + read()).decode(errors="replace")
    finally:
        if proc.poll() is None:
            proc.kill()
        os.close(master)
    assert proc.returncode == 130, err
    names = sorted(p.name for p in out.iterdir())
    assert names == ["fit.json", "overlay.png", "report.md", "rig.toml"], names
    rig = (out / "rig.toml").read_text()
    assert "# INTERRUPTED" in rig and "INTERRUPTED" in rig.split("description")[1]
    import tomllib

    assert set(tomllib.loads(rig)["set"]) == {"K_f", "J_eps", "J_p"}
    assert "**INTERRUPTED**" in (out / "report.md").read_text()
    assert "Traceback" not in err


# -- a heli-mj run as data -------------------------------------------------------------------


def test_run_folder_and_mcap_as_data(tmp_path):
    """Plumbing: a heli-mj run folder (its MCAP) reads as an experiment of the run's own
    sampling, initial pose and length, and identify takes it end to end. (A run carries the
    paper's synthetic disturbance, which a replay leaves out, so its fit is no physics check.)"""
    from heli_mj.identify.data import load_experiment

    out = tmp_path / "run"
    assert (
        main(
            [
                "run",
                "--plant",
                "analytic",
                "--duration",
                "3",
                "--no-video",
                "--no-plots",
                "--no-overlay-run",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    for path in (out, out / "run.mcap"):
        exp = load_experiment(path)
        assert exp.n == 3000 and exp.dt == pytest.approx(1e-3, rel=1e-9)
        assert np.degrees(exp.angles[0, :2]) == pytest.approx([30.0, 18.0], abs=0.2)
        assert np.isfinite(exp.v).all() and np.abs(exp.v).max() > 0.1
    # a killed run's log (cut in half): the samples of its whole chunks, a prefix of the run
    cut = tmp_path / "killed"
    cut.mkdir()
    data = (out / "run.mcap").read_bytes()
    (cut / "run.mcap.partial").write_bytes(data[: len(data) // 2])
    part = load_experiment(cut)
    assert 50 <= part.n < 3000
    full = load_experiment(out)
    assert np.array_equal(part.angles, full.angles[: part.n])
    assert np.array_equal(part.v, full.v[: part.n])
    fit = tmp_path / "fit"
    assert main(["identify", str(out), "--fit", "K_f", "--out", str(fit)]) == 0
    assert (fit / "rig.toml").is_file() and (fit / "report.md").is_file()


@pytest.mark.parametrize("plant", ["analytic", "mujoco"])
def test_replay_matches_the_loop(plant):
    """Plumbing (the same plant code on both sides): the applied voltages of a closed-loop
    run (without the paper's disturbance), replayed open loop, give the run's angles back:
    sample k is the state at t_k and its voltages act over [t_k, t_k+1), as in the loop.
    The only difference is the start estimate (a + c t^2 over three samples)."""
    from heli_mj.identify.data import ExperimentData
    from heli_mj.identify.rollout import ModelSpec, simulate
    from heli_mj.jobs.experiment import run_experiment
    from heli_mj.settings import RunConfig

    cfg = RunConfig.from_dict({"plant": plant, "duration": 1.0, "disturbance_scale": 0.0})
    tr = run_experiment(cfg).trajectory
    exp = ExperimentData("run", tr.t, tr.u, tr.x[:, [0, 1, 4]])
    sim = simulate(ModelSpec(plant, "paper"), {}, exp)
    assert np.abs(sim - exp.angles).max() < 1e-6


def test_a_refused_candidate_is_a_penalty_and_a_refused_start_an_error(
    analytic_data, tmp_path, capsys
):
    """A MuJoCo rig with J_eps below what its helicopter and arm give cannot be built: inside
    a search that candidate reads pi everywhere (the fit moves away); as the start, it is
    one line, exit 2."""
    from heli_mj.identify.data import load_csv
    from heli_mj.identify.rollout import ModelSpec, simulate

    ident, _ = analytic_data
    exp = load_csv(ident)
    sim = simulate(ModelSpec("mujoco", "paper"), {"plant_params": {"J_eps": 0.1}}, exp)
    assert (sim == math.pi).all()
    rc = main(
        [
            "identify",
            str(ident),
            "--fit",
            "K_f",
            "--set",
            "J_eps=0.1",
            "--plant",
            "mujoco",
            "--out",
            str(tmp_path / "o"),
        ]
    )
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "J_eps" in err and len(err.split("\n")) == 1, err


def test_bad_steady_points(tmp_path, capsys):
    """One side of the map without points cannot be fitted; a steady file without its
    voltage column is refused; both one line naming the file, exit 2."""
    for name, text, expect in (
        (
            "one-side.csv",
            "vs_V,eps_ss_rad\n1,0.1\n2,0.2\n3,0.3\n4,0.4\n",
            "negative side of the thrust map is not identifiable",
        ),
        ("no-voltage.csv", "volts,eps_ss_rad\n1,0.1\n2,0.2\n3,0.3\n4,0.4\n", "missing column vs_V"),
    ):
        (tmp_path / name).write_text(text)
        rc = main(["identify", "--steady", str(tmp_path / name), "--out", str(tmp_path / "o")])
        err = capsys.readouterr().err.strip()
        assert rc == 2 and name in err and expect in err and len(err.split("\n")) == 1, err
        assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_workers_give_the_serial_fit(analytic_data, tmp_path):
    """Plumbing: CMA-ES generations and Jacobian columns on two study workers (a process
    pool) give the very fit of one process: rollouts are deterministic and the search
    sees them in the same order."""
    ident, _ = analytic_data
    fits = []
    for jobs in (1, 2):
        res = identify(
            IdentifyRequest(
                out=tmp_path / f"j{jobs}",
                identification=(ident,),
                fit=("K_f", "J_p"),
                dofs=("elevation", "pitch"),
                global_budget=14,
                max_evaluations=10,
                jobs=jobs,
                encoder_counts=COUNTS,
            )
        )
        fits.append([p["value"] for p in res.info["parameters"]])
    assert fits[0] == fits[1]


def test_the_static_map_is_the_plants_map_of_half_the_voltage():
    """identify's total-voltage map (linear in p1, for the fit) and the plant's per-motor
    map (heli_mj.actuation.thrust_map, compiled) are two formulations of the benchmark's
    C1 map: F(v_s) = 2 p2+ q(v_s / 2) with the knees and ratio of motor_settings(), at
    1e-12 over both branches and both knees."""
    from heli_mj.actuation.thrust_map import equivalent_voltage
    from heli_mj.identify.thrust_map import BENCHMARK, PiecewiseThrustMap

    for m in (BENCHMARK, PiecewiseThrustMap(-0.000581, -10.42, 0.001307, 18.79)):
        s = m.motor_settings()
        v = np.concatenate([np.linspace(-25, 25, 2001), [m.v_sn, m.v_sp, 0.0]])
        plant = np.array(
            [
                2.0
                * m.p2_pos
                * equivalent_voltage(
                    x / 2.0,
                    s["thrust_knee_V"],
                    s["thrust_knee_reverse_V"],
                    s["thrust_reverse_ratio"],
                )
                for x in v
            ]
        )
        np.testing.assert_allclose(m(v), plant, rtol=1e-12, atol=1e-14)
