"""Build the three FMUs from their Python sources with PythonFMU.

Each FMU carries the library modules it needs under a package name private to
that FMU (``ems_<block>_<hash>``, the hash over the bundled sources), and its
entry module gets the same suffix.  PythonFMU runs every FMU in the host's one
interpreter and imports by module name, so without this two FMUs with
same-named modules would share one copy, and an FMU loaded into a process that
has already imported ``maglev_cosim`` would silently run the host's copy.
"""

from __future__ import annotations

import hashlib
import re
import shutil
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

LIBRARY = Path(__file__).resolve().parent


@dataclass(frozen=True)
class FmuSpec:
    name: str  # model name and file name: build/<name>.fmu
    folder: str  # fmus/<folder>/
    script: str  # entry module in that folder
    modules: tuple[str, ...]  # library modules bundled


_COMMON = ("params", "design", "interface", "fmi_slave")

FMUS = (
    FmuSpec("Plant", "plant", "plant_fmu.py", _COMMON + ("plant",)),
    FmuSpec("Controller", "controller", "controller_fmu.py",
            _COMMON + ("sampling", "controller")),
    FmuSpec("CurrentLoop", "current_loop", "current_loop_fmu.py",
            _COMMON + ("sampling", "current_loop")),
)


# PythonFMU 0.7.0 re-executes the entry module at every instantiation and then drops one
# reference too many to the module's globals dict (a Py_DECREF of the borrowed result of
# PyModule_GetDict), so the second instance of an FMU in a process crashes.  Holding one
# more reference per execution keeps the count balanced.
_KEEPALIVE = """

# --- added by build_fmus.py: balances PythonFMU 0.7.0's extra Py_DECREF of this
# module's globals at every instantiation (see maglev_cosim/build.py)
try:
    _PYTHONFMU_GLOBALS_REFS
except NameError:
    _PYTHONFMU_GLOBALS_REFS = []
_PYTHONFMU_GLOBALS_REFS.append(globals())
"""


def private_name(spec: FmuSpec, fmus_root: Path) -> str:
    """The package name private to this FMU build: changes whenever its code changes."""
    h = hashlib.sha256()
    for m in spec.modules:
        h.update((LIBRARY / f"{m}.py").read_bytes())
    h.update((fmus_root / spec.folder / spec.script).read_bytes())
    h.update(_KEEPALIVE.encode())
    return f"ems_{spec.folder}_{h.hexdigest()[:10]}"


def build_fmu(spec: FmuSpec, fmus_root: Path, out_dir: Path) -> Path:
    from pythonfmu import FmuBuilder  # build-time dependency only

    pkg = private_name(spec, fmus_root)
    src_dir = fmus_root / spec.folder
    with tempfile.TemporaryDirectory(prefix=f"build_{spec.name}_") as tmp:
        stage = Path(tmp)
        lib = stage / pkg
        lib.mkdir()
        (lib / "__init__.py").write_text(f'"""Library bundled into {spec.name}.fmu."""\n')
        for m in spec.modules:
            shutil.copy2(LIBRARY / f"{m}.py", lib / f"{m}.py")
        code = (src_dir / spec.script).read_text()
        code = re.sub(r"\bmaglev_cosim\b", pkg, code) + _KEEPALIVE
        script = stage / f"{Path(spec.script).stem}_{pkg.rsplit('_', 1)[1]}.py"
        script.write_text(code)
        docs = None
        if (src_dir / "readme.md").exists():  # the FMU's documentation/: the readme only
            docs = stage / "documentation"
            docs.mkdir()
            shutil.copy2(src_dir / "readme.md", docs / "readme.md")
        out_dir.mkdir(parents=True, exist_ok=True)
        dest = out_dir / f"{spec.name}.fmu"
        path_before = list(sys.path)
        try:
            built = FmuBuilder.build_FMU(script, dest=dest, project_files=[lib],
                                         documentation_folder=docs)
        finally:
            # the builder imports the staged code; forget it, or an FMU loaded later in
            # this process would run these staged copies instead of its own
            sys.path[:] = path_before
            for name in [m for m in sys.modules
                         if m == script.stem or m == pkg or m.startswith(pkg + ".")]:
                del sys.modules[name]
    return Path(built)


def build_all(fmus_root: Path, out_dir: Path) -> list[Path]:
    return [build_fmu(spec, fmus_root, out_dir) for spec in FMUS]
