"""Controllers from other toolchains (issue 21): FMUs, a process in lockstep, pacing, live.

The truths here are not heli-mj's own code:

- the FMUs are compiled in the test from C (``examples/fmu/``, gcc, the FMI headers that
  fmpy ships) and run through fmpy; their trajectory must equal that of the same law
  written in Python (``examples/fmu/pid.py``) to 1e-12 — a C compiler, an FMI runtime
  and a socket in between, so agreement is evidence, not plumbing;
- the lockstep clients are separate processes (Python and C) on 127.0.0.1;
- the live view is read by a WebSocket client speaking Foxglove's protocol, and what it
  receives is compared with the run's MCAP.
"""

from __future__ import annotations

import asyncio
import json
import os
import shutil
import signal
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from heli_mj.jobs.experiment import RunConfig, run_experiment
from heli_mj.loop.controller import ControllerError

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
sys.path.insert(0, str(EXAMPLES / "fmu"))

fmpy = pytest.importorskip("fmpy")
from build import build_fmu  # noqa: E402  (examples/fmu/build.py)
from pid import PID  # noqa: E402  (examples/fmu/pid.py)

TOL = 1e-12
ENV = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}


def _cli(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "heli_mj.cli", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=ENV,
        cwd=ROOT,
    )


@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> dict[str, Path]:
    if shutil.which("gcc") is None:
        pytest.skip("gcc is needed to build the test FMUs")
    out = tmp_path_factory.mktemp("fmu")
    return {
        "fmi2": build_fmu(out, 2),
        "fmi3": build_fmu(out, 3),
        "me": build_fmu(out, 2, name="me.fmu", cosimulation=False),
        "platform": build_fmu(out, 2, name="platform.fmu", platform="darwin64"),
        "no_output": build_fmu(out, 3, name="no_output.fmu", drop_output="u_back"),
        "extra_input": build_fmu(out, 2, name="extra_input.fmu", extra_input="humidity"),
    }


def _run(controller, **kw):
    cfg = RunConfig(
        **{
            "plant": "analytic",
            "case": "case1",
            "duration": 2.0,
            **kw,
            **({"controller": controller} if isinstance(controller, str) else {}),
        }
    )
    return run_experiment(cfg, controller=None if isinstance(controller, str) else controller)


def _same(a, b) -> float:
    """The largest difference of two runs' states and commands."""
    assert a.trajectory.n == b.trajectory.n
    return max(
        float(np.max(np.abs(a.trajectory.x - b.trajectory.x))),
        float(np.max(np.abs(a.trajectory.u_ctrl - b.trajectory.u_ctrl))),
    )


# -- FMU -------------------------------------------------------------------------------


@pytest.mark.parametrize("version", ["fmi2", "fmi3"])
def test_an_fmu_gives_the_trajectory_of_the_same_law_in_python(fmus, version):
    """The C law in an FMI 2.0 / 3.0 FMU and the Python law: the same run to 1e-12."""
    fmu = _run(str(fmus[version]))
    python = _run(PID(1e-3))
    assert fmu.trajectory.n == 2000
    assert _same(fmu, python) <= TOL
    # the run is not trivial: the law moved the rig (case 1's faults are compensated)
    assert np.ptp(fmu.trajectory.u_ctrl[:, 0]) > 1.0


def test_fmu_parameters_are_set_per_run_and_by_the_sidecar(fmus, tmp_path):
    """--controller-param / controller_params reach the FMU (a different K_i is a
    different run, equal to the Python law with that K_i); a sidecar renames and sets."""
    a = _run(str(fmus["fmi2"]), controller_params={"K_i": 5.0, "K_eps": 30.0})
    b = _run(PID(1e-3, K_i=5.0, K_eps=30.0))
    assert _same(a, b) <= TOL
    assert _same(a, _run(PID(1e-3))) > 1e-6
    side = tmp_path / "ctl.fmu"
    shutil.copy(fmus["fmi3"], side)
    (tmp_path / "ctl.toml").write_text("[parameters]\nK_dp = 3.0\n")
    assert _same(_run(str(side)), _run(PID(1e-3, K_dp=3.0))) <= TOL
    (tmp_path / "ctl.toml").write_text('[outputs]\nu_front = "nonexistent"\n')
    with pytest.raises(ControllerError, match="no variable 'nonexistent'"):
        _run(str(side))


@pytest.mark.parametrize(
    "which, message",
    [
        ("me", "no co-simulation interface"),
        ("platform", "no binary for this platform"),
        ("no_output", "no variable 'u_back'"),
        ("extra_input", "FMU input 'humidity' is not a heli-mj signal"),
    ],
)
def test_a_mismatched_fmu_is_one_line_exit_2(fmus, tmp_path, which, message):
    p = _cli(
        "run",
        "--plant",
        "analytic",
        "--controller",
        str(fmus[which]),
        "--duration",
        "1",
        "--no-video",
        "--out",
        str(tmp_path / "r"),
    )
    assert p.returncode == 2, p.stderr
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and message in lines[0], p.stderr
    assert "Traceback" not in p.stderr
    assert not (tmp_path / "r").exists() or not any((tmp_path / "r").iterdir())


def test_an_fmu_that_is_not_a_zip_or_has_no_description_is_one_line(tmp_path):
    bad = tmp_path / "bad.fmu"
    bad.write_text("not a zip")
    with pytest.raises(ControllerError, match="not an FMU"):
        _run(str(bad))
    import zipfile

    with zipfile.ZipFile(bad, "w") as z:
        z.writestr("readme.txt", "no model description")
    with pytest.raises(ControllerError, match="modelDescription.xml"):
        _run(str(bad))


def test_an_fmi_error_status_mid_run_ends_it_with_the_reason_and_a_whole_mcap(fmus, tmp_path):
    """fmi2DoStep returning fmi2Error at t = 0.5 s: one line, the MCAP closed and holding
    the 500 periods before."""
    from heli_mj.records.mcap import read_summary

    out = tmp_path / "r"
    p = _cli(
        "run",
        "--plant",
        "analytic",
        "--controller",
        str(fmus["fmi2"]),
        "--controller-param",
        "fail_at=0.5",
        "--duration",
        "2",
        "--no-video",
        "--no-plots",
        "--out",
        str(out),
    )
    assert p.returncode != 0
    assert "doStep at t = 0.5000 s failed" in p.stderr, p.stderr
    assert "Traceback" not in p.stderr
    summary = read_summary(out / "run.mcap")
    assert summary["topics"]["/heli/state"][2] == 500, summary


def test_an_fmu_run_has_the_records_of_a_python_run_and_its_identity(fmus, tmp_path):
    """heli-mj run with an FMU on the MuJoCo rig: the same files and MCAP topics as the
    Python law, the same numbers, and config.json holds the FMU's GUID and sha256."""
    import hashlib

    from heli_mj.records.mcap import read_summary

    a, b = tmp_path / "fmu", tmp_path / "py"
    pa = _cli(
        "run", "--controller", str(fmus["fmi2"]), "--duration", "1", "--no-video", "--out", str(a)
    )
    pb = _cli(
        "run",
        "--controller",
        f"{EXAMPLES / 'fmu' / 'pid.py'}:make",
        "--duration",
        "1",
        "--no-video",
        "--out",
        str(b),
    )
    assert pa.returncode == 0 and pb.returncode == 0, pa.stderr + pb.stderr
    copies = {"controller.fmu", "controller.py"}  # each run keeps its own controller file
    assert sorted(p.name for p in a.iterdir() if p.name not in copies) == sorted(
        p.name for p in b.iterdir() if p.name not in copies
    )
    assert (a / "controller.fmu").is_file() and (b / "controller.py").is_file()
    sa, sb = read_summary(a / "run.mcap"), read_summary(b / "run.mcap")
    assert sa["topics"] == sb["topics"]
    ma, mb = (json.loads((d / "metrics.json").read_text()) for d in (a, b))
    for key in ("rms_elev_last10_deg", "rms_pitch_last10_deg", "max_abs_u_V"):
        if key in ma:
            assert ma[key] == pytest.approx(mb[key], abs=1e-12), key
    ident = json.loads((a / "config.json").read_text())["controller"]
    assert ident["kind"] == "fmu" and ident["fmi_version"] == "2.0"
    assert ident["guid"] == "{8c4e810f-3df3-4a00-8276-176fa3c9f001}"
    assert ident["sha256"] == hashlib.sha256(fmus["fmi2"].read_bytes()).hexdigest()


# -- lockstep --------------------------------------------------------------------------


class _Server:
    def __init__(self, cmd: list[str]) -> None:
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True, start_new_session=True)
        line = self.proc.stdout.readline()
        assert line.startswith("listening on "), line
        self.port = int(line.split()[-1])
        self.spec = f"tcp://127.0.0.1:{self.port}"

    def stop(self) -> None:
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        self.proc.wait(timeout=10)


@pytest.fixture
def python_server(request):
    servers = []

    def start(*options: str) -> _Server:
        s = _Server([sys.executable, str(EXAMPLES / "lockstep" / "pid_server.py"), "0", *options])
        servers.append(s)
        return s

    yield start
    for s in servers:
        s.stop()


@pytest.fixture(scope="module")
def c_server_binary(tmp_path_factory) -> Path:
    if shutil.which("gcc") is None:
        pytest.skip("gcc is needed to build the C lockstep client")
    exe = tmp_path_factory.mktemp("c") / "pid_server"
    subprocess.run(
        [
            "gcc",
            "-O2",
            "-ffp-contract=off",
            f"-I{EXAMPLES / 'fmu'}",
            "-o",
            str(exe),
            str(EXAMPLES / "lockstep" / "pid_server.c"),
        ],
        check=True,
    )
    return exe


def test_a_python_process_in_lockstep_gives_the_python_trajectory(python_server):
    s = python_server()
    assert _same(_run(s.spec), _run(PID(1e-3))) <= TOL


def test_a_c_process_in_lockstep_gives_the_python_trajectory(c_server_binary):
    s = _Server([str(c_server_binary), "0"])
    try:
        assert _same(_run(s.spec), _run(PID(1e-3))) <= TOL
    finally:
        s.stop()


@pytest.mark.parametrize(
    "options, message",
    [
        (("--slow", "5"), "no reply within 0.5 s at t = 0.0000 s"),
        (("--drop-at", "0.3"), "closed the connection at t = 0.3000 s"),
        (("--garbage-at", "0.2"), "is not a heli-mj lockstep reply"),
    ],
)
def test_a_slow_vanishing_or_garbled_peer_ends_the_run_with_a_reason_and_a_whole_mcap(
    python_server, tmp_path, options, message
):
    from heli_mj.records.mcap import read_summary

    s = python_server(*options)
    out = tmp_path / "r"
    p = _cli(
        "run",
        "--plant",
        "analytic",
        "--controller",
        f"{s.spec}?timeout=0.5",
        "--duration",
        "2",
        "--no-video",
        "--no-plots",
        "--out",
        str(out),
        timeout=120,
    )
    assert p.returncode != 0
    assert message in p.stderr, p.stderr
    assert "Traceback" not in p.stderr
    summary = read_summary(out / "run.mcap")  # closed and readable
    assert summary["topics"]["/heli/state"][2] < 2000


def test_no_listener_and_bad_addresses_are_one_line(tmp_path):
    import socket

    with socket.socket() as probe:  # a port nobody listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    p = _cli(
        "run",
        "--plant",
        "analytic",
        "--controller",
        f"tcp://127.0.0.1:{port}",
        "--duration",
        "1",
        "--no-video",
        "--out",
        str(tmp_path / "r"),
    )
    assert p.returncode == 2 and "cannot connect" in p.stderr, p.stderr
    for spec in ("tcp://127.0.0.1", "tcp://:80", "tcp://h:1?timeout=-1", "tcp://h:1?foo=2"):
        p = _cli(
            "run",
            "--plant",
            "analytic",
            "--controller",
            spec,
            "--no-video",
            "--out",
            str(tmp_path / "s"),
        )
        assert p.returncode == 2, (spec, p.stderr)
        assert len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr


def test_a_study_runs_fmu_and_lockstep_controllers(fmus, python_server, tmp_path):
    """Both kinds in a study of two workers: every row ok, and the FMU's and the
    process's rows equal the Python law's (the same law three ways)."""
    from heli_mj.jobs.study import load_study
    from heli_mj.jobs.study.runner import run_study
    from heli_mj.jobs.study.store import Store

    s = python_server()
    shutil.copy(fmus["fmi3"], tmp_path / "pid3.fmu")
    text = (
        f'name = "toolchains"\nplant = "analytic"\ndesigns = []\n'
        f'controllers = ["pid3.fmu", "{s.spec}", "{EXAMPLES / "fmu" / "pid.py"}:make"]\n'
        'cases = ["case1"]\nduration = 2.0\nseed = 3\n'
    )
    path = tmp_path / "study.toml"
    path.write_text(text)
    result = run_study(load_study(path), tmp_path / "out", jobs=2)
    assert result.complete
    with Store.open_existing(tmp_path / "out") as store:
        rows = store.rows()
    assert len(rows) == 3 and {r["status"] for r in rows} == {"ok"}, rows
    rms = {r["rms_elev_last10_deg"] for r in rows}
    assert max(rms) - min(rms) <= 1e-12, rows


# -- real-time pacing --------------------------------------------------------------------


def test_the_pacer_sleeps_to_the_clock_and_counts_overruns():
    """A fake clock: blocks on time sleep the difference; a late block is an overrun
    only when it is more than one period (scaled) behind."""
    from heli_mj.loop.pacing import Pacer

    now = [0.0]
    slept = []
    pacer = Pacer(2.0, clock=lambda: now[0], sleep=lambda s: slept.append(s))
    assert pacer.block_size(1e-3) == 10
    pacer.start(1e-3)
    now[0] = 0.002
    pacer.wait(10)  # 10 ms of simulation at 2x: due at 5 ms, 3 ms early
    assert slept == [pytest.approx(0.003)]
    now[0] = 0.0104  # 20 periods due at 10 ms: 0.4 ms late, less than 0.5 ms (Ts / 2)
    pacer.wait(20)
    now[0] = 0.030  # 30 periods due at 15 ms: 15 ms late
    pacer.wait(30)
    m = pacer.metrics()
    assert (m["realtime_blocks"], m["realtime_overruns"]) == (3, 1)
    assert m["realtime_max_lag_s"] == pytest.approx(0.015)
    for bad in (0.0, -1.0, float("nan"), 1e9, True):
        with pytest.raises(ValueError):
            Pacer(bad)


def test_a_paced_run_takes_its_time_and_changes_no_number():
    from heli_mj.loop.pacing import Pacer

    free = run_experiment(RunConfig(plant="analytic", case="case3", duration=0.5))
    t0 = time.perf_counter()
    paced = run_experiment(
        RunConfig(plant="analytic", case="case3", duration=0.5), pacer=Pacer(2.0)
    )
    wall = time.perf_counter() - t0
    assert wall >= 0.5 / 2.0 * 0.95, wall
    assert np.array_equal(free.trajectory.x, paced.trajectory.x)
    assert paced.metrics["realtime_factor"] == 2.0
    assert paced.metrics["realtime_blocks"] == 49  # 50 blocks of 10 ms, the last not waited
    assert "realtime_factor" not in free.metrics


# -- live view ---------------------------------------------------------------------------


def test_the_live_view_serves_the_mcap_topics_and_messages(tmp_path):
    """A Foxglove WebSocket client on 127.0.0.1 reads the advertised channels while a
    paced run streams; topics, schema names and message bytes are the MCAP's."""
    pytest.importorskip("foxglove")
    websockets = pytest.importorskip("websockets")
    from mcap.reader import make_reader

    from heli_mj.jobs.run import record_run
    from heli_mj.records.live import LiveView

    live = LiveView(port=0)
    out = tmp_path / "r"
    cfg = RunConfig(plant="analytic", case="case3", duration=1.5)
    done = threading.Event()
    errors = []

    def run() -> None:
        try:
            time.sleep(0.5)  # let the client connect first
            record_run(cfg, out, video=False, plots=False, realtime=1.0, live=live)
        except BaseException as exc:  # noqa: BLE001 - reported by the test
            errors.append(exc)
        finally:
            done.set()

    async def client() -> tuple[dict, list[tuple[int, int, bytes]]]:
        channels: dict[int, dict] = {}
        got: list[tuple[int, int, bytes]] = []
        async with websockets.connect(
            f"ws://127.0.0.1:{live.port}", subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"]
        ) as ws:
            subscribed = {}
            deadline = time.monotonic() + 30
            while time.monotonic() < deadline and len(got) < 40:
                try:
                    msg = await asyncio.wait_for(ws.recv(), timeout=5)
                except TimeoutError:
                    break
                if isinstance(msg, str):
                    op = json.loads(msg)
                    if op.get("op") == "status" and "Unknown channel" in op.get("message", ""):
                        # foxglove-sdk 0.30 may refuse a subscription sent at once after
                        # a channel's advertisement (a race on its side): ask again
                        await asyncio.sleep(0.2)
                        await ws.send(
                            json.dumps(
                                {
                                    "op": "subscribe",
                                    "subscriptions": [
                                        {"id": sid, "channelId": cid}
                                        for sid, cid in subscribed.items()
                                    ],
                                }
                            )
                        )
                    if op.get("op") == "advertise":
                        subs = []
                        for ch in op["channels"]:
                            channels[ch["id"]] = ch
                            if ch["topic"] == "/heli/state":
                                sid = len(subscribed) + 1
                                subscribed[sid] = ch["id"]
                                subs.append({"id": sid, "channelId": ch["id"]})
                        if subs:
                            await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                elif msg[0] == 1:  # message data: opcode, subscription id, log time, payload
                    sid, log_time = struct.unpack_from("<IQ", msg, 1)
                    got.append((subscribed[sid], log_time, bytes(msg[13:])))
        return channels, got

    thread = threading.Thread(target=run)
    thread.start()
    try:
        channels, got = asyncio.run(client())
    finally:
        thread.join(timeout=60)
        live.close()
    assert done.is_set() and not errors, errors
    with open(out / "run.mcap", "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        mcap_topics = {
            c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()
        }
        state = {m.log_time: m.data for _, c, m in reader.iter_messages(topics=["/heli/state"])}
    live_topics = {c["topic"]: c["schemaName"] for c in channels.values()}
    assert live_topics.items() <= mcap_topics.items(), (live_topics, mcap_topics)
    assert {"/heli/state", "/heli/command", "/heli/reference", "/tf"} <= set(live_topics)
    assert len(got) >= 20
    for _, log_time, payload in got:
        assert state[log_time] == payload


def test_a_study_publishes_its_progress_on_the_live_view():
    """/study/progress carries JSON {done, total, ...} that a WebSocket client reads."""
    pytest.importorskip("foxglove")
    websockets = pytest.importorskip("websockets")
    from heli_mj.records.live import TOPIC_STUDY, LiveView

    live = LiveView(port=0)
    stop = threading.Event()

    def publish() -> None:
        k = 0
        while not stop.is_set():
            live.study_status(k, 100, study="s")
            k += 1
            time.sleep(0.02)

    async def client() -> list[dict]:
        got: list[dict] = []
        async with websockets.connect(
            f"ws://127.0.0.1:{live.port}", subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"]
        ) as ws:
            while len(got) < 3:
                msg = await asyncio.wait_for(ws.recv(), timeout=10)
                if isinstance(msg, str):
                    op = json.loads(msg)
                    ids = [c["id"] for c in op.get("channels", []) if c["topic"] == TOPIC_STUDY]
                    if ids or "Unknown channel" in op.get("message", ""):
                        await asyncio.sleep(0.2)
                        cid = ids[0] if ids else channel[0]
                        channel[:] = [cid]
                        await ws.send(
                            json.dumps(
                                {"op": "subscribe", "subscriptions": [{"id": 1, "channelId": cid}]}
                            )
                        )
                elif msg[0] == 1:
                    got.append(json.loads(bytes(msg[13:])))
        return got

    channel: list[int] = []
    thread = threading.Thread(target=publish)
    thread.start()
    try:
        got = asyncio.run(client())
    finally:
        stop.set()
        thread.join()
        live.close()
    assert all(g["total"] == 100 and g["study"] == "s" for g in got)
    assert [g["done"] for g in got] == sorted(g["done"] for g in got)


def test_an_fmu_run_replays_from_its_own_copy(fmus, tmp_path):
    """The FMU (and its sidecar) is copied into the run folder, the replay runs the copy
    wherever the folder is, to the same metrics; an edited copy is refused, one line."""
    src = tmp_path / "src"
    src.mkdir()
    shutil.copy(fmus["fmi2"], src / "law.fmu")
    (src / "law.toml").write_text("[parameters]\nK_i = 7.0\n")
    run = tmp_path / "run"
    p = _cli(
        "run",
        "--plant",
        "analytic",
        "--controller",
        str(src / "law.fmu"),
        "--duration",
        "1",
        "--no-video",
        "--no-plots",
        "--out",
        str(run),
    )
    assert p.returncode == 0, p.stderr
    assert (run / "controller.fmu").read_bytes() == (src / "law.fmu").read_bytes()
    assert (run / "controller.toml").read_text() == "[parameters]\nK_i = 7.0\n"
    shutil.rmtree(src)  # the original is gone: the replay needs only the run folder
    again = tmp_path / "again"
    p = _cli(
        "run", "--config", str(run / "config.json"), "--no-video", "--no-plots", "--out", str(again)
    )
    assert p.returncode == 0, p.stderr
    a, b = (json.loads((d / "metrics.json").read_text()) for d in (run, again))
    assert a["rms_elev_last10_deg"] == b["rms_elev_last10_deg"]
    with open(run / "controller.fmu", "ab") as f:
        f.write(b"\0")
    p = _cli(
        "run", "--config", str(run / "config.json"), "--no-video", "--out", str(tmp_path / "third")
    )
    assert p.returncode == 2 and "is not the one that ran" in p.stderr, p.stderr


def test_a_study_shows_its_latest_logged_run_on_the_live_view(tmp_path):
    """A finished run's MCAP, forwarded by :meth:`LiveView.show_run`, reaches a WebSocket
    client with the MCAP's message bytes, its times shifted so that each run shown starts
    a second after the last one ended (the session's time never runs backwards), and
    /study/progress names the run shown."""
    pytest.importorskip("foxglove")
    websockets = pytest.importorskip("websockets")
    from mcap.reader import make_reader

    from heli_mj.jobs.run import record_run
    from heli_mj.records.live import LiveView

    out = tmp_path / "r"
    record_run(
        RunConfig(plant="analytic", case="case3", duration=0.5), out, video=False, plots=False
    )
    with open(out / "run.mcap", "rb") as f:
        state = {
            m.log_time: m.data for _, c, m in make_reader(f).iter_messages(topics=["/heli/state"])
        }
    end = max(state)
    live = LiveView(port=0)
    shown: list[tuple] = []
    stop = threading.Event()

    def forward() -> None:
        k = 0
        while not stop.is_set() and k < 40:
            live.show_run(out / "run.mcap", f"run-{k}")
            deadline = time.monotonic() + 10
            while (
                live.shown is None or live.shown[1] != f"run-{k}"
            ) and time.monotonic() < deadline:
                time.sleep(0.01)
            shown.append(live.shown)
            k += 1
            time.sleep(0.3)

    async def client() -> tuple[list[tuple[int, bytes]], list[dict]]:
        got: list[tuple[int, bytes]] = []
        progress: list[dict] = []
        subs: dict[int, str] = {}
        async with websockets.connect(
            f"ws://127.0.0.1:{live.port}", subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"]
        ) as ws:
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline and (len(got) < 600 or not progress):
                try:
                    msg = await asyncio.wait_for(ws.recv(), timeout=10)
                except TimeoutError:
                    break
                if isinstance(msg, str):
                    op = json.loads(msg)
                    if op.get("op") == "advertise":
                        new = []
                        for ch in op["channels"]:
                            if ch["topic"] in ("/heli/state", "/study/progress"):
                                sid = len(subs) + 1
                                subs[sid] = ch["topic"]
                                new.append({"id": sid, "channelId": ch["id"]})
                        if new:
                            await asyncio.sleep(0.2)  # foxglove-sdk's subscription race
                            await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
                elif msg[0] == 1:
                    sid, log_time = struct.unpack_from("<IQ", msg, 1)
                    if subs[sid] == "/heli/state":
                        got.append((log_time, bytes(msg[13:])))
                    else:
                        progress.append(json.loads(bytes(msg[13:])))
        return got, progress

    thread = threading.Thread(target=forward)
    thread.start()
    try:
        got, progress = asyncio.run(client())
    finally:
        stop.set()
        thread.join(timeout=60)
        live.close()
    offsets = sorted({round(s[2] * 1e9) for s in shown if s is not None})
    assert len(offsets) >= 2
    # each shown run starts a second after the previous one ended
    for a, b in zip(offsets, offsets[1:], strict=False):
        assert b == a + end + 1_000_000_000
    assert len(got) >= 600
    for log_time, payload in got:
        base = max(o for o in offsets if o <= log_time)
        assert state[log_time - base] == payload
    assert [t for t, _ in got] == sorted(t for t, _ in got)
    assert any(p.get("latest_run", "").startswith("run-") for p in progress)


def test_study_live_with_logged_runs_shows_each_new_run(tmp_path, monkeypatch, capsys):
    """``heli-mj study --live --log-runs`` hands each newly logged run to the live view
    (the view's forwarding is tested above); without ``--log-runs`` it says that only the
    progress is shown."""
    pytest.importorskip("foxglove")
    from heli_mj.cli import main
    from heli_mj.records import live as live_module

    shown: list[tuple[str, str]] = []
    monkeypatch.setattr(
        live_module.LiveView,
        "show_run",
        lambda self, path, run_id="": shown.append((str(path), run_id)),
    )
    study = tmp_path / "s.toml"
    study.write_text(
        'name = "live"\nplant = "analytic"\ndesigns = ["integrated"]\ngains = ["paper"]\n'
        'cases = ["case3"]\nduration = 0.3\nseed = 1\nsamples = 3\n'
        '[vary.params.K_f]\ndist = "uniform"\nlow = 0.9\nhigh = 1.1\nrelative = true\n'
    )
    out = tmp_path / "out"
    args = ["study", str(study), "--out", str(out), "--jobs", "1", "--live", "0"]
    assert main([*args, "--log-runs"]) == 0
    assert shown and all(Path(p).is_file() and Path(p).parent.name == rid for p, rid in shown)
    assert len({rid for _, rid in shown}) == len(shown)  # each run shown once
    capsys.readouterr()
    assert main([*args[:3], str(tmp_path / "out2"), *args[4:]]) == 0
    assert "add --log-runs to see its latest run too" in capsys.readouterr().out
