import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory) -> Path:
    """The three FMUs, built once per test session from the working tree."""
    from maglev_cosim.build import build_all

    out = tmp_path_factory.mktemp("fmus")
    build_all(ROOT / "fmus", out)
    return out


sys.path.insert(0, str(Path(__file__).resolve().parent))
