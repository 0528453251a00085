"""The README's main command, in a fresh clone of the committed tree."""

import csv
import os
import re
import shutil
import subprocess
import sys

import pytest

from tests.helpers import ROOT


def readme_commands():
    text = (ROOT / "README.md").read_text()
    return re.findall(r"```sh\n(.*?)\n```", text, flags=re.S)


def test_readme_gives_the_two_commands():
    blocks = readme_commands()
    main, tests = blocks[0], blocks[1]
    assert "build_fmus.py" in main and "maglev-cosim run lift" in main
    assert "pip install -e ." in main
    assert 'pip install -e ".[test]"' in tests and "pytest" in tests
    ci = (ROOT / ".ci" / "run").read_text()
    assert tests.strip() in ci  # CI runs exactly the README's test command


@pytest.mark.slow
def test_main_command_in_a_fresh_clone_writes_csv_and_png(tmp_path):
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("needs a git checkout")
    clone = tmp_path / "clone"
    subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True)
    # the README's main command without its venv and pip steps (this interpreter has
    # the dependencies); PYTHONPATH points at the clone's own library
    env = {**os.environ, "PYTHONPATH": str(clone / "src")}
    subprocess.run([sys.executable, "build_fmus.py"], cwd=clone, env=env, check=True,
                   capture_output=True)
    proc = subprocess.run([sys.executable, "-m", "maglev_cosim.ems.cli", "run", "lift", "--quiet"],
                          cwd=clone, env=env, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "settling time" in proc.stdout and "overshoot" in proc.stdout
    out = clone / "out"
    assert (out / "lift.png").stat().st_size > 10_000
    with (out / "lift.csv").open() as f:
        rows = list(csv.reader(f))
    assert rows[0][:2] == ["time", "Plant.z"]
    assert float(rows[-1][0]) == pytest.approx(1.5)
    assert float(rows[-1][1]) == pytest.approx(5e-3, abs=1e-6)
