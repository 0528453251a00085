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
import subprocess
import sys
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

LIBRARY = Path(__file__).resolve().parent


@dataclass(frozen=True)
class FmuSpec:
    name: str  # model name and file name: build/<name>.fmu
    folder: str  # fmus/<folder>/
    script: str  # entry module in that folder
    modules: tuple[str, ...]  # library modules bundled


_COMMON = ("params", "design", "interface", "units", "model_description", "fmi_slave")

FMUS = (
    FmuSpec("Plant", "plant", "plant_fmu.py", _COMMON + ("plant",)),
    FmuSpec("Controller", "controller", "controller_fmu.py",
            _COMMON + ("sampling", "controller")),
    FmuSpec("CurrentLoop", "current_loop", "current_loop_fmu.py",
            _COMMON + ("sampling", "current_loop")),
)


# PythonFMU 0.7.0 re-executes the entry module at every instantiation and then drops one
# reference too many to the module's globals dict (a Py_DECREF of the borrowed result of
# PyModule_GetDict), so the second instance of an FMU in a process crashes.  The entry
# module therefore adds one reference per execution, to a list in the bundled package.
# It is kept to two statements: PythonFMU also keeps each compiled copy of it.
_ENTRY = """from {pkg}.fmu_entry import {cls}  # noqa: F401
__import__("{pkg}.fmu_entry").fmu_entry.GLOBALS_REFS.append(globals())
"""
_ENTRY_FOOTER = """

# build_fmus.py: references that balance PythonFMU 0.7.0's extra Py_DECREF of the entry
# module's globals at every instantiation (see maglev_cosim/build.py)
GLOBALS_REFS: list = []
"""


def private_name(spec: FmuSpec, fmus_root: Path) -> str:
    """The package name private to this FMU build: changes whenever its code changes."""
    h = hashlib.sha256()
    for m in spec.modules:
        h.update((LIBRARY / f"{m}.py").read_bytes())
    h.update((fmus_root / spec.folder / spec.script).read_bytes())
    h.update((_ENTRY + _ENTRY_FOOTER).encode())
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
        (lib / "fmu_entry.py").write_text(re.sub(r"\bmaglev_cosim\b", pkg, code)
                                          + _ENTRY_FOOTER)
        # PythonFMU executes the entry module again at every instantiation: let that be a
        # cached import, not a new class each time (which it would keep: memory per instance)
        script = stage / f"{Path(spec.script).stem}_{pkg.rsplit('_', 1)[1]}.py"
        script.write_text(_ENTRY.format(pkg=pkg, cls=spec.name))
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
    _install_shim(Path(built), spec.name)
    return Path(built)


def compile_shim(dest: Path) -> Path:
    """Compile native/fmu_shim.c for this machine's Python (see the file for why)."""
    import sysconfig

    import fmpy

    gcc = shutil.which("gcc") or shutil.which("cc")
    if gcc is None:
        raise BuildError("no C compiler (gcc) found: it builds the FMUs' native entry points")
    cfg = sysconfig.get_config_var
    if not cfg("Py_ENABLE_SHARED"):
        raise BuildError("this Python has no shared libpython; the FMUs need one to run in "
                         "hosts that are not Python processes")
    libpython = str(Path(cfg("LIBDIR")) / cfg("INSTSONAME"))
    cmd = [gcc, "-shared", "-fPIC", "-O2", "-Wall", "-Wextra", "-Werror",
           f"-I{Path(fmpy.__file__).parent / 'c-code'}", f"-I{sysconfig.get_paths()['include']}",
           f'-DSHIM_LIBPYTHON="{libpython}"', f'-DSHIM_LIBPYTHON_SONAME="{cfg("INSTSONAME")}"',
           f'-DSHIM_PYTHON_DIR="python{cfg("VERSION")}"',
           str(LIBRARY / "native" / "fmu_shim.c"), "-o", str(dest), "-ldl", "-lpthread"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise BuildError(f"compiling the FMU shim failed:\n{proc.stderr}")
    return dest


def _install_shim(fmu: Path, model: str) -> None:
    """Put the shim in front of PythonFMU's library: binaries/linux64/<model>.so is the
    shim, PythonFMU's library becomes binaries/linux64/pythonfmu-export.so."""
    ours = f"binaries/linux64/{model}.so"
    with tempfile.TemporaryDirectory() as tmp:
        shim = compile_shim(Path(tmp) / "shim.so")
        rebuilt = Path(tmp) / fmu.name
        with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(rebuilt, "w",
                                                           zipfile.ZIP_DEFLATED) as zout:
            for item in zin.infolist():
                data = zin.read(item.filename)
                if item.filename == ours:
                    zout.writestr("binaries/linux64/pythonfmu-export.so",
                                  patch_pythonfmu_exit(data))
                    zout.write(shim, ours)
                else:
                    zout.writestr(item, data)
        shutil.move(rebuilt, fmu)


def elf_symbol_offset(data: bytes, name: str) -> int:
    """File offset of a function symbol in an x86-64 ELF shared library (from .symtab)."""
    import struct

    if data[:4] != b"\x7fELF" or data[4] != 2 or data[5] != 1:
        raise BuildError("not a 64-bit little-endian ELF file")
    shoff, = struct.unpack_from("<Q", data, 0x28)
    shentsize, shnum, _ = struct.unpack_from("<HHH", data, 0x3A)
    sections = [struct.unpack_from("<IIQQQQIIQQ", data, shoff + k * shentsize)
                for k in range(shnum)]
    for sh in sections:
        if sh[1] != 2:  # SHT_SYMTAB
            continue
        strtab = sections[sh[6]]
        for k in range(sh[5] // sh[9]):
            st_name, _, _, shndx, value, _ = struct.unpack_from("<IBBHQQ", data,
                                                                 sh[4] + k * sh[9])
            end = data.index(b"\0", strtab[4] + st_name)
            if data[strtab[4] + st_name:end].decode() == name and 0 < shndx < shnum:
                sec = sections[shndx]
                return value - sec[3] + sec[4]  # address -> file offset
    raise BuildError(f"symbol {name} not found")


# PythonFMU 0.7.0 (its issue #229): at process exit its destructor function
# finalizePythonInterpreter resets the static shared_ptr<PyState> that the C++
# runtime may already have destroyed, and so decrements a freed reference count:
# heap corruption ("corrupted double-linked list"), now and then, when a process
# that used its FMUs exits.  The static's own destructor releases the state once;
# the function is made to return at once.
_FINALIZE_START = bytes.fromhex("f30f1efa55660fefc0")  # endbr64; push %rbp; pxor ...


def patch_pythonfmu_exit(data: bytes) -> bytes:
    off = elf_symbol_offset(data, "finalizePythonInterpreter")
    if data[off:off + len(_FINALIZE_START)] != _FINALIZE_START:
        raise BuildError("PythonFMU's finalizePythonInterpreter is not the code this build "
                         "knows (PythonFMU 0.7.0, linux64): refusing to patch it")
    return data[:off + 4] + b"\xc3" + data[off + 5:]  # after endbr64: ret


class BuildError(RuntimeError):
    """The FMUs cannot be built here: says what is missing."""


def build_all(fmus_root: Path, out_dir: Path) -> list[Path]:
    return [build_fmu(spec, fmus_root, out_dir) for spec in FMUS]
