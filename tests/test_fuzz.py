"""Fuzzing every input family through the command line (hypothesis).

Each family starts from a valid document (a scenario file, a study file, a gains file,
a replay configuration) or a valid command line, and hypothesis mutates it: a value
replaced by another type, an overflowing or non-finite number, a huge or negative
number, a string, a boolean, a list, a table; a key deleted or an unknown key added;
arguments reordered, dropped or replaced. Whatever comes out, ``heli-mj`` must end
with exit 0, 1 or 2, print no traceback and, on an error, exactly one line that is
not "unexpected error".

This is a property test of the input layer (plumbing). Valid mutants are run for
real, kept cheap (analytic plant, 0.05 s, no plots/video); the examples are
derandomised, so CI sees the same cases every time. ``HELI_MJ_FUZZ_EXAMPLES`` sets the
cases per family (default 100); the count is printed in pytest's summary.
"""

from __future__ import annotations

import copy
import json
import os
import tempfile
import tomllib
from pathlib import Path
from typing import Any

import pytest

hypothesis = pytest.importorskip("hypothesis")
import tomli_w  # noqa: E402
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from heli_mj.cli import main  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = int(os.environ.get("HELI_MJ_FUZZ_EXAMPLES", "100"))
FUZZ = settings(
    max_examples=EXAMPLES,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
CHEAP = ["--duration", "0.05", "--no-video", "--no-plots", "--no-overlay-run"]

# -- values and mutations ---------------------------------------------------------------

NASTY_NUMBERS = st.sampled_from(
    [
        0,
        -1,
        1,
        2**63,
        -(2**63) - 1,
        10**400,
        1e308,
        -1e308,
        float("inf"),
        float("-inf"),
        float("nan"),
        5e-324,
        -0.0,
        1e12,
        86400.0,
        1e-9,
    ]
)
SCALARS = st.one_of(
    NASTY_NUMBERS,
    st.booleans(),
    st.integers(min_value=-(10**30), max_value=10**30),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12),
    st.sampled_from(
        [
            "",
            "1.0",
            "true",
            "nan",
            "case3",
            "integrated",
            "../etc/passwd",
            "/dev/zero",
            "é\x00",
            "a" * 300,
        ]
    ),
)
VALUES = st.one_of(
    SCALARS,
    st.lists(SCALARS, max_size=4),
    st.dictionaries(st.text(max_size=6), SCALARS, max_size=3),
)


def _paths(doc: Any, prefix: tuple = ()) -> list[tuple]:
    """Every key path of a nested document (dict keys and list indices)."""
    out = [prefix] if prefix else []
    if isinstance(doc, dict):
        for k, v in doc.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            out += _paths(v, (*prefix, i))
    return out


@st.composite
def mutated(draw: Any, base: dict[str, Any]) -> dict[str, Any]:
    """``base`` with one to three mutations."""
    doc = copy.deepcopy(base)
    for _ in range(draw(st.integers(1, 3))):
        paths = _paths(doc)
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent: Any = doc
        for key in path[:-1]:
            parent = parent[key]
        last = path[-1]
        action = draw(st.sampled_from(["replace", "replace", "replace", "delete", "add"]))
        if action == "replace":
            parent[last] = draw(VALUES)
        elif action == "delete":
            del parent[last]
        elif isinstance(parent, dict):
            parent[draw(st.text(min_size=1, max_size=8))] = draw(VALUES)
        else:
            parent.append(draw(VALUES))
    return doc


def _toml(doc: dict[str, Any]) -> str | None:
    try:
        return tomli_w.dumps(doc)
    except (TypeError, ValueError):  # TOML cannot say None or a bare top-level array
        return None


# -- the check --------------------------------------------------------------------------


def _counted(pytestconfig: Any, family: str) -> None:
    """Count a case for the summary line (``conftest.pytest_terminal_summary``)."""
    counts = getattr(pytestconfig, "heli_fuzz_cases", None)
    if counts is None:
        counts = pytestconfig.heli_fuzz_cases = {}
    counts[family] = counts.get(family, 0) + 1


def check_cli(capsys: Any, argv: list[str]) -> int:
    here = os.getcwd()
    with tempfile.TemporaryDirectory() as cwd:  # relative paths land in a scratch folder
        os.chdir(cwd)
        try:
            rc = main(argv)
        finally:
            os.chdir(here)
    captured = capsys.readouterr()
    # a progress bar is cleared with a carriage return: the terminal shows what follows
    err = "\n".join(ln.rsplit("\r", 1)[-1] for ln in captured.err.split("\n"))
    lines = [ln for ln in err.split("\n") if ln.strip()]
    assert rc in (0, 1, 2), (argv, rc, err)
    assert "Traceback" not in captured.err and "Traceback" not in captured.out, (argv, err)
    # a run that ran and diverged (e.g. travel running away with the printed gains, a
    # divergence since the runaway rule) is exit 1 with its summary on stdout, no error
    failed_run = rc == 1 and not lines and "  DIVERGED: " in captured.out
    if rc != 0 and not failed_run:
        assert len(lines) == 1, (argv, err)
        assert "unexpected error" not in err, (argv, err)
    return rc


# -- the families -----------------------------------------------------------------------

SCENARIO = tomllib.loads((ROOT / "examples" / "scenarios" / "sensor-faults.toml").read_text())
SCENARIO["reference"] = tomllib.loads((ROOT / "examples" / "scenarios" / "lab.toml").read_text())[
    "reference"
]
STUDY = {
    "name": "fuzz",
    "plant": "analytic",
    "designs": ["integrated"],
    "gains": ["paper"],
    "cases": ["case3"],
    "duration": 0.05,
    "seed": 1,
    "vary": {
        "params": {"K_f": {"values": [1.0], "relative": True}},
        "noise_std": {"values": [0.001]},
    },
    "report": {"worst": 1, "success_deg": 1.0},
}
CONFIG = {
    "plant": "analytic",
    "case": "case3",
    "design": "integrated",
    "gains": "paper",
    "duration": 0.05,
    "seed": 0,
    "dt_control": 0.001,
    "noise_std": 0.001,
    "filter_hz": 7.0,
    "disturbance_scale": 1.0,
    "x0_deg": [30.0, 18.0, 0.0, 0.0],
    "plant_params": {"K_f": 0.5},
    "fault_scale": 1.0,
    "fault_shift_s": 0.0,
}


def _gains_doc() -> dict[str, Any]:
    from heli_mj_controllers.gains import corrected_gains

    d = json.loads(json.dumps(corrected_gains("integrated").to_dict()))
    d.pop("provenance", None)
    return d


GAINS = _gains_doc()


@FUZZ
@given(doc=mutated(SCENARIO))
def test_fuzz_scenario_files(capsys, pytestconfig, doc):
    text = _toml(doc)
    if text is None:
        return
    _counted(pytestconfig, "scenario")
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "s.toml"
        path.write_text(text)
        check_cli(
            capsys,
            [
                "run",
                "--plant",
                "analytic",
                "--case",
                str(path),
                *CHEAP,
                "--out",
                str(Path(d) / "out"),
            ],
        )


@FUZZ
@given(doc=mutated(STUDY))
def test_fuzz_study_files(capsys, pytestconfig, doc):
    text = _toml(doc)
    if text is None:
        return
    _counted(pytestconfig, "study")
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "s.toml"
        path.write_text(text)
        from heli_mj.jobs.study import study as study_module

        old, study_module.MAX_RUNS = study_module.MAX_RUNS, 20  # a valid mutant stays small
        try:
            check_cli(capsys, ["study", str(path), "--jobs", "1", "--out", str(Path(d) / "o")])
        finally:
            study_module.MAX_RUNS = old


@FUZZ
@given(doc=mutated(GAINS))
def test_fuzz_gains_files(capsys, pytestconfig, doc):
    _counted(pytestconfig, "gains")
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "g.json"
        path.write_text(json.dumps(doc))
        check_cli(
            capsys,
            [
                "run",
                "--plant",
                "analytic",
                "--gains",
                str(path),
                *CHEAP,
                "--out",
                str(Path(d) / "out"),
            ],
        )


@FUZZ
@given(doc=mutated(CONFIG), wrapped=st.booleans())
def test_fuzz_replay_configs(capsys, pytestconfig, doc, wrapped):
    _counted(pytestconfig, "replay config")
    if wrapped:  # a run's config.json: the replay block is what runs
        doc = {"config": CONFIG, "replay": doc}
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "config.json"
        path.write_text(json.dumps(doc))
        rc = check_cli(capsys, ["run", "--config", str(path), "--out", str(Path(d) / "out")])
        if rc == 0:  # what a valid mutant ran is bounded by the document: keep it cheap
            assert json.loads((Path(d) / "out" / "metrics.json").read_text())


RUN_OPTIONS = [
    "--plant",
    "--case",
    "--design",
    "--gains",
    "--seed",
    "--set",
    "--x0-deg",
    "--dt-control",
    "--noise-std",
    "--controller",
    "--encoder-counts",
    "--rate-source",
    "--rate-filter-hz",
    "--sensor-delay",
    "--command-limit",
    "--slew",
    "--command-delay",
    "--duration",
    "--config",
]
TOKENS = st.one_of(
    st.sampled_from(RUN_OPTIONS),
    st.sampled_from(
        [
            "analytic",
            "mujoco",
            "case3",
            "integrated",
            "paper",
            "corrected",
            "K_f=1e308",
            "J_p=1e-7",
            "K_f=nan",
            "720,0",
            "1,2,3",
            "-1",
            "0",
            "nan",
            "inf",
            "1e308",
            "x.py:make",
            "estimated",
            "=",
            "--",
            "-",
            "",
        ]
    ),
    st.text(max_size=8),
    NASTY_NUMBERS.map(str),
)


@FUZZ
@given(tokens=st.lists(TOKENS, max_size=8))
def test_fuzz_run_arguments(capsys, pytestconfig, tokens):
    _counted(pytestconfig, "run arguments")
    with tempfile.TemporaryDirectory() as d:
        # the cheap options last: argparse keeps the last of a repeated option, so a valid
        # command line stays a 0.05 s analytic run
        check_cli(
            capsys, ["run", *tokens, "--plant", "analytic", *CHEAP, "--out", str(Path(d) / "out")]
        )


STUDY_OPTIONS = ["--jobs", "--report", "--out", "--log-runs", "--scheduler", "--batch"]


@FUZZ
@given(tokens=st.lists(st.one_of(st.sampled_from(STUDY_OPTIONS), TOKENS), max_size=6))
def test_fuzz_study_arguments(capsys, pytestconfig, tokens):
    _counted(pytestconfig, "study arguments")
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "s.toml"
        path.write_text(tomli_w.dumps(STUDY))
        check_cli(capsys, ["study", str(path), *tokens, "--jobs", "1", "--out", str(Path(d) / "o")])
