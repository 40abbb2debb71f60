"""Test-wide setup: headless EGL rendering, chosen before anything imports MuJoCo."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    """The number of fuzz cases each input family ran (tests/test_fuzz.py)."""
    counts = getattr(config, "heli_fuzz_cases", None)
    if counts:
        terminalreporter.write_line(
            f"fuzz cases: {sum(counts.values())} ("
            + ", ".join(f"{k} {v}" for k, v in counts.items())
            + ")"
        )
