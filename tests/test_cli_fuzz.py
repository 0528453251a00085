"""Property-based runs of the command line, each in a process of its own: random numbers
(nan, inf, huge, negative, zero, garbage) and names for the run settings, and random
damage to the SSP (a file cut at a random byte, a file deleted, a number attribute
made garbage).  Whatever the input: no traceback, no internal error, no hang past
`TIMEOUT`, a refusal in one line (or, for several problems, a first line and one
indented line each) with exit status 2 (1 for a run that failed), and when the exit
status is 0 the result files exist.  Every run is short (--stop-time 0.002)."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

TIMEOUT = 60  # s, per run
EXAMPLES = int(os.environ.get("MAGLEV_FUZZ_EXAMPLES", "25"))  # more: set it


NUMBERS = st.one_of(
    st.sampled_from(["nan", "inf", "-inf", "1e300", "-1e300", "1e308", "0", "-0", "1e-300",
                     "-1e-5", "5e-5", "1e-4", "2e-4", "0.002", "0.00201", "1e6", "abc", "",
                     "1_0", "0x10", "1e999"]),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-10, 10).map(str),
)
# stop times stay short or invalid (a long valid run is not what this is about)
STOP_TIMES = st.sampled_from(["0.002", "0.002", "0.002", "0.00201", "nan", "inf", "-1", "0",
                              "-1e-5", "1e300", "abc", "1e-300"])
TEXT = st.text(st.characters(codec="utf-8", exclude_categories=("Cs", "Cc")), max_size=12)
COMPONENTS = st.one_of(st.sampled_from(["Plant", "Controller", "CurrentLoop", "Foo", ""]), TEXT)
VARIABLES = st.one_of(
    st.sampled_from(["Plant.M", "Plant.F_ext", "Plant.v[1]", "Plant.m_load", "Plant.rail[2]",
                     "Controller.Kp_z", "Controller.z_cmd", "Controller.Ts", "Controller.land",
                     "CurrentLoop.Kp", "CurrentLoop.V_max", "Plant.h_max", "Plant.steps",
                     "Plant.", ".M", "Plant.gap[1]", "Foo.bar"]),
    TEXT)


def option(name: str, value: str) -> list[str]:
    """`--name value`, or `--name=value` where the value starts with '-' (argparse)."""
    return [f"{name}={value}"] if value.startswith("-") else [name, value]


@st.composite
def cli_arguments(draw) -> list[str]:
    args = option("--stop-time", draw(STOP_TIMES))
    for _ in range(draw(st.integers(0, 2))):
        args += option("--set", f"{draw(VARIABLES)}={draw(NUMBERS)}")
    if draw(st.booleans()):
        args += option("--step", f"{draw(COMPONENTS)}={draw(NUMBERS)}")
    if draw(st.integers(0, 4)) == 0:
        args += option("--base-step", draw(NUMBERS))
    if draw(st.integers(0, 3)) == 0:
        args += option("--output-interval", draw(NUMBERS))
    if draw(st.integers(0, 4)) == 0:
        fmu = draw(st.sampled_from(["", "x.fmu", ".", "Plant.fmu"]))
        args += option("--replace", f"{draw(COMPONENTS)}={fmu}")
    if draw(st.integers(0, 4)) == 0:
        args += ["--mode", draw(st.sampled_from(["default", "libcosim", "ecos"]))]
    return args


def run_cli(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    try:
        return subprocess.run([sys.executable, "-m", "maglev_cosim.ems.cli", "run", "lift",
                               "--quiet", "--no-plot", "--out", "out", *args], cwd=cwd,
                              capture_output=True, text=True, timeout=TIMEOUT)
    except subprocess.TimeoutExpired:
        pytest.fail(f"no answer within {TIMEOUT} s: {args}")


def check(proc: subprocess.CompletedProcess, out: Path, what: object) -> None:
    err = proc.stderr
    assert "Traceback" not in err, (what, err)
    assert "internal error" not in err, (what, err)
    assert proc.returncode in (0, 1, 2), (what, proc.returncode, err)
    if proc.returncode == 0:
        assert (out / "lift.csv").stat().st_size > 0, what
        summary = json.loads((out / "summary.json").read_text())
        assert summary["complete"] is True, what
        return
    said = [line for line in err.splitlines() if not line.startswith("  note:")]
    assert said and said[0].startswith("maglev-cosim"), (what, err)
    if len(said) > 1:  # a list: a first line, then one indented line per problem
        assert re.fullmatch(r"maglev-cosim: \d+ problems:", said[0]), (what, err)
        assert all(line.startswith("  ") for line in said[1:]), (what, err)
        assert len(said) == int(said[0].split()[1]) + 1, (what, err)


@pytest.mark.slow
def test_random_command_lines_never_end_in_a_traceback(system_ssp, fmu_dir, tmp_path_factory):
    @settings(max_examples=EXAMPLES, deadline=None, derandomize=True,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
    @given(cli_arguments())
    def one(args):
        cwd = tmp_path_factory.mktemp("cli")
        shutil.copy(fmu_dir / "Plant.fmu", cwd / "Plant.fmu")
        (cwd / "x.fmu").write_text("not an FMU")
        proc = run_cli(["--ssp", str(system_ssp), *args], cwd)
        check(proc, cwd / "out", args)

    one()


@st.composite
def mutations(draw) -> tuple:
    kind = draw(st.sampled_from(["truncate", "delete", "garbage", "garbage"]))
    return (kind, draw(st.integers(0, 10**6)), draw(st.floats(0.0, 1.0)),
            draw(st.one_of(st.sampled_from(["abc", "nan", "inf", "-inf", "1e400", "", "--",
                                            "0x10", "1,5", "1e300", "-1e300", "0", "-1",
                                            "1e-300", " 1", "1e-5", "&amp;", "<"]), TEXT)))


def mutate(folder: Path, mutation: tuple) -> str:
    """Damage the unpacked SSP in `folder`; says how."""
    kind, pick, where, garbage = mutation
    files = sorted(p for p in folder.rglob("*") if p.is_file())
    texts = [p for p in files if p.suffix in (".ssd", ".ssv")]
    if kind == "truncate":
        f = texts[pick % len(texts)]
        data = f.read_bytes()
        f.write_bytes(data[:int(where * len(data))])
        return f"{f.name} cut at byte {int(where * len(data))}"
    if kind == "delete":
        f = files[pick % len(files)]
        f.unlink()
        return f"{f.name} deleted"
    candidates = []
    for f in texts:
        text = f.read_text()
        for m in re.finditer(r'(\w+)="(-?[0-9][0-9.eE+-]*)"', text):
            candidates.append((f, m))
    f, m = candidates[pick % len(candidates)]
    text = f.read_text()
    if garbage in ("&amp;", "<"):  # as it is: an entity, and XML that is not well-formed
        value = garbage
    else:
        value = garbage.replace("&", "&amp;").replace('"', "&quot;").replace("<", "&lt;")
    f.write_text(text[:m.start(2)] + value + text[m.end(2):])
    return f"{f.name}: {m.group(1)}={m.group(2)} made {value!r}"


@pytest.mark.slow
def test_a_damaged_ssp_is_refused_in_one_line(system_ssp, tmp_path_factory):
    @settings(max_examples=EXAMPLES, deadline=None, derandomize=True,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
    @given(mutations(), st.booleans())
    def one(mutation, packed):
        cwd = tmp_path_factory.mktemp("ssp")
        folder = cwd / "system"
        with zipfile.ZipFile(system_ssp) as z:
            z.extractall(folder)
        what = mutate(folder, mutation)
        target = folder
        if packed:  # the same damage inside an .ssp archive
            target = cwd / "damaged.ssp"
            with zipfile.ZipFile(target, "w") as z:
                for p in sorted(folder.rglob("*")):
                    if p.is_file():
                        z.write(p, p.relative_to(folder).as_posix())
        proc = run_cli(["--ssp", str(target), "--stop-time", "0.002"], cwd)
        check(proc, cwd / "out", what)

    one()
