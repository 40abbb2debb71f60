"""Build the example controller FMUs (FMI 2.0 and 3.0 co-simulation) from ``pid_law.h``.

    python examples/fmu/build.py OUT_DIR        # writes OUT_DIR/pid2.fmu and pid3.fmu

needs gcc and fmpy (``pip install 'heli-mj[fmi]'``: its FMI headers are used), and is
what a Simulink, OpenModelica or Dymola export produces in miniature: a zip with
``modelDescription.xml`` and ``binaries/<platform>/pid.so``. heli-mj runs either with
``heli-mj run --controller OUT_DIR/pid2.fmu``. The tests build broken variants with the
keyword arguments of :func:`build_fmu` (model exchange only, another platform, an
output missing, an extra input).
"""

from __future__ import annotations

import re
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
GUID = "{8c4e810f-3df3-4a00-8276-176fa3c9f001}"
INPUTS = (
    "elevation",
    "pitch",
    "elevation_rate",
    "pitch_rate",
    "elevation_ref",
    "pitch_ref",
    "elevation_rate_ref",
    "pitch_rate_ref",
)
OUTPUTS = {"u_front": 10, "u_back": 11}
PARAMETERS = {
    "K_eps": (20, 40.0),
    "K_p": (21, 10.0),
    "K_deps": (22, 15.0),
    "K_dp": (23, 2.0),
    "K_i": (24, 20.0),
    "u_trim": (25, 0.0),
    "fail_at": (26, 1e300),
}


def _headers() -> Path:
    import fmpy

    return Path(fmpy.__file__).parent / "c-code"


def _variables(
    drop_output: str | None, extra_input: str | None
) -> list[tuple[str, int, str, float | None]]:
    out: list[tuple[str, int, str, float | None]] = [
        (n, vr, "input", 0.0) for vr, n in enumerate(INPUTS)
    ]
    if extra_input:
        out.append((extra_input, 8, "input", 0.0))
    out += [(n, vr, "output", None) for n, vr in OUTPUTS.items() if n != drop_output]
    out += [(n, vr, "parameter", v) for n, (vr, v) in PARAMETERS.items()]
    return out


def model_description(
    version: int,
    *,
    cosimulation: bool = True,
    drop_output: str | None = None,
    extra_input: str | None = None,
) -> str:
    """The ``modelDescription.xml`` of the example FMU."""
    variables = _variables(drop_output, extra_input)
    iface = (
        '<CoSimulation modelIdentifier="pid" canHandleVariableCommunicationStepSize="true"/>'
        if cosimulation
        else '<ModelExchange modelIdentifier="pid"/>'
    )
    lines = []
    if version == 2:
        head = (
            f'<fmiModelDescription fmiVersion="2.0" modelName="pid" guid="{GUID}" '
            'numberOfEventIndicators="0">'
        )
        for name, vr, causality, start in variables:
            var = "fixed" if causality == "parameter" else "continuous"
            real = f'<Real start="{start!r}"/>' if start is not None else "<Real/>"
            lines.append(
                f'<ScalarVariable name="{name}" valueReference="{vr}" '
                f'causality="{causality}" variability="{var}">{real}</ScalarVariable>'
            )
        outputs = "".join(
            f'<Unknown index="{i + 1}"/>' for i, v in enumerate(variables) if v[2] == "output"
        )
        structure = f"<ModelStructure><Outputs>{outputs}</Outputs></ModelStructure>"
    else:
        head = f'<fmiModelDescription fmiVersion="3.0" modelName="pid" instantiationToken="{GUID}">'
        lines.append(
            '<Float64 name="time" valueReference="99" causality="independent" '
            'variability="continuous"/>'
        )
        for name, vr, causality, start in variables:
            var = ' variability="fixed"' if causality == "parameter" else ""
            st = f' start="{start!r}"' if start is not None else ""
            lines.append(
                f'<Float64 name="{name}" valueReference="{vr}" causality="{causality}"{var}{st}/>'
            )
        outputs = "".join(
            f'<Output valueReference="{v[1]}"/>' for v in variables if v[2] == "output"
        )
        structure = f"<ModelStructure>{outputs}</ModelStructure>"
    body = "\n    ".join(lines)
    return (
        f'<?xml version="1.0" encoding="UTF-8"?>\n{head}\n  {iface}\n  <ModelVariables>\n'
        f"    {body}\n  </ModelVariables>\n  {structure}\n</fmiModelDescription>\n"
    )


def _stubs(version: int, source: str) -> str:
    """Every other FMI function of the header, returning an error status: fmpy binds all
    of them when it loads an FMU, the controller never calls them."""
    header = (_headers() / f"fmi{version}Functions.h").read_text()
    names = re.findall(
        rf"FMI{version}_Export\s+fmi{version}\w+TYPE\s+(fmi{version}\w+)\s*;", header
    )
    have = set(re.findall(rf"\b(fmi{version}\w+)\s*\(", source))
    return "".join(f"int {n}(void) {{ return 3; }}\n" for n in names if n not in have)


def build_fmu(
    out: Path,
    version: int = 2,
    *,
    name: str | None = None,
    cosimulation: bool = True,
    platform: str | None = None,
    drop_output: str | None = None,
    extra_input: str | None = None,
) -> Path:
    """Compile and zip the example FMU into ``out``; returns its path."""
    import fmpy

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    source = (HERE / f"fmi{version}_pid.c").read_text()
    platform = platform or (fmpy.platform if version == 2 else fmpy.platform_tuple)
    fmu = out / (name or f"pid{version}.fmu")
    with tempfile.TemporaryDirectory(prefix="heli-mj-fmu-build-") as tmp:
        stubs = Path(tmp) / "stubs.c"
        stubs.write_text(_stubs(version, source))
        lib = Path(tmp) / "pid.so"
        cmd = [
            "gcc",
            "-shared",
            "-fPIC",
            "-O2",
            "-ffp-contract=off",
            f'-DPID_GUID="{GUID}"',
            f"-I{_headers()}",
            f"-I{HERE}",
            str(HERE / f"fmi{version}_pid.c"),
            str(stubs),
            "-o",
            str(lib),
        ]
        subprocess.run(cmd, check=True, capture_output=True, text=True)
        with zipfile.ZipFile(fmu, "w") as z:
            z.writestr(
                "modelDescription.xml",
                model_description(
                    version,
                    cosimulation=cosimulation,
                    drop_output=drop_output,
                    extra_input=extra_input,
                ),
            )
            z.write(lib, f"binaries/{platform}/pid.so")
    return fmu


if __name__ == "__main__":
    target = Path(sys.argv[1] if len(sys.argv) > 1 else ".")
    for v in (2, 3):
        print(build_fmu(target, v))
