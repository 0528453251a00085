from pathlib import Path

import pytest

from tests.helpers import ROOT


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory) -> Path:
    """The three FMUs, built once per test session from the working tree."""
    from maglev_cosim.ems import ssp_writer
    from maglev_cosim.ems.build import build_all

    out = tmp_path_factory.mktemp("fmus")
    build_all(ROOT / "fmus", out)
    ssp_writer.pack(ROOT / "ssp", out, out / "EMSVehicle.ssp")
    return out


@pytest.fixture(scope="session")
def native_dir(tmp_path_factory) -> Path:
    """The native twins (build/native/ as build_fmus.py builds it), once per session."""
    import shutil

    from maglev_cosim.ems.build import build_native_all

    if shutil.which("gcc") is None:
        pytest.skip("gcc is needed for the native FMUs")
    out = tmp_path_factory.mktemp("native")
    build_native_all(out)
    return out


@pytest.fixture(scope="session")
def native_ssp(native_dir) -> Path:
    """build/EMSVehicle-native.ssp as build_fmus.py packs it."""
    from maglev_cosim.ems import ssp_writer

    return ssp_writer.pack(ROOT / "ssp", native_dir, native_dir / "EMSVehicle-native.ssp")


@pytest.fixture(scope="session")
def system_ssp(fmu_dir) -> Path:
    """build/EMSVehicle.ssp as build_fmus.py packs it, from this session's FMUs."""
    return fmu_dir / "EMSVehicle.ssp"


@pytest.fixture()
def ssp_folder(system_ssp, tmp_path) -> Path:
    """An unpacked copy of the system, for tests that edit it."""
    import zipfile

    folder = tmp_path / "system"
    with zipfile.ZipFile(system_ssp) as z:
        z.extractall(folder)
    return folder


@pytest.fixture()
def python_loop(monkeypatch) -> None:
    """Runs step in the master's Python loop (tests that patch its Port calls)."""
    from maglev_cosim.cosim import compiled

    monkeypatch.setattr(compiled, "available", lambda: "the Python loop in this test")


@pytest.fixture(scope="session")
def lag(tmp_path_factory) -> Path:
    """The plain-C Lag test FMU (tests/cfmu/lag.c), built once per session."""
    import shutil

    from tests.cfmu.build_lag import build_lag_fmu

    if shutil.which("gcc") is None:
        pytest.skip("gcc is needed to build the C test FMU")
    return build_lag_fmu(tmp_path_factory.mktemp("lag"))
