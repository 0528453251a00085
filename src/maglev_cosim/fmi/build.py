"""Build FMUs from Python entry modules with PythonFMU.

An entry module (``fmus/<block>/<block>_fmu.py``) names a block's interface and
model class on `BlockSlave`.  The library modules it needs are found by following
its imports inside ``maglev_cosim`` (nothing is listed by hand); each must import
only the standard library, pythonfmu or other bundled modules, so the FMU runs in
any host with a Python.  They are bundled under a package name private to that
FMU (``ems_<block>_<hash>``, the hash over the bundled sources), and the entry
module gets the same suffix: PythonFMU runs every FMU in the host's one
interpreter and imports by module name, so without this two FMUs with same-named
modules would share one copy, and an FMU loaded into a process that has already
imported ``maglev_cosim`` would silently run the host's copy.

May import: the standard library, pythonfmu and fmpy (build time only) and
``maglev_cosim.errors``.  It knows no block: the application lists them.
"""

from __future__ import annotations

import ast
import hashlib
import re
import shutil
import subprocess
import sys
import tempfile
import zipfile
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

from ..archive import write_zip
from ..errors import BuildError

PACKAGE = Path(__file__).resolve().parents[1]  # the maglev_cosim folder
PACKAGE_NAME = PACKAGE.name
# what bundled code may import besides itself
_ALLOWED = set(sys.stdlib_module_names) | {"pythonfmu", "__future__"}


@dataclass(frozen=True)
class FmuSpec:
    name: str  # model name and file name: <out>/<name>.fmu
    entry: Path  # the PythonFMU entry module (defines class <name>)
    documentation: tuple[Path, ...] = field(default=())  # files for documentation/


def _module_file(dotted: str) -> Path | None:
    """The file of a module of this package (`maglev_cosim.x.y`), or None."""
    parts = dotted.split(".")
    if parts[0] != PACKAGE_NAME:
        return None
    base = PACKAGE.joinpath(*parts[1:])
    if (base / "__init__.py").exists():
        return base / "__init__.py"
    if base.with_suffix(".py").exists():
        return base.with_suffix(".py")
    return None


def _dotted(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports(path: Path) -> Iterable[tuple[str, int]]:
    """(absolute module name, line) of every import in a file; `from x import y` also
    yields x.y, which is a module where y is one."""
    tree = ast.parse(path.read_text(), str(path))
    if path.is_relative_to(PACKAGE):
        here = _dotted(path).split(".")
        pkg = here if path.name == "__init__.py" else here[:-1]
    else:  # an entry module: its absolute imports are what counts
        pkg = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, node.lineno
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg[:len(pkg) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            yield mod, node.lineno
            for a in node.names:
                yield f"{mod}.{a.name}", node.lineno


def bundled_modules(entry: Path) -> list[Path]:
    """Every module of this package that `entry` needs, with the packages' __init__.py
    on their way; refuses one that imports a third-party package."""
    found: dict[Path, None] = {}
    todo = [entry]
    seen = set()
    while todo:
        path = todo.pop()
        if path in seen:
            continue
        seen.add(path)
        for mod, line in _imports(path):
            top = mod.split(".")[0]
            if top == PACKAGE_NAME:
                f = _module_file(mod)
                if f is None:
                    continue  # a name imported from a module, not a module
                parts = mod.split(".")
                for k in range(1, len(parts)):  # the packages it lives in
                    init = _module_file(".".join(parts[:k]))
                    if init is not None and init.name == "__init__.py":
                        found.setdefault(init)
                        todo.append(init)
                found.setdefault(f)
                todo.append(f)
            elif top not in _ALLOWED and path != entry:
                raise BuildError(f"{path.relative_to(PACKAGE.parent)} line {line} imports "
                                 f"{mod!r}: code bundled into an FMU may import only the "
                                 "standard library and pythonfmu")
    return sorted(found, key=lambda p: p.relative_to(PACKAGE).as_posix())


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
# module's globals at every instantiation (see maglev_cosim/fmi/build.py)
GLOBALS_REFS: list = []
"""


def _slug(name: str) -> str:
    return re.sub(r"(?<!^)(?=[A-Z])", "_", name).lower()


def private_name(spec: FmuSpec) -> str:
    """The package name private to this FMU build: changes whenever its code changes."""
    h = hashlib.sha256()
    for path in bundled_modules(spec.entry):
        h.update(path.relative_to(PACKAGE).as_posix().encode())
        h.update(path.read_bytes())
    h.update(spec.entry.read_bytes())
    h.update((_ENTRY + _ENTRY_FOOTER).encode())
    return f"ems_{_slug(spec.name)}_{h.hexdigest()[:10]}"


def build_fmu(spec: FmuSpec, out_dir: Path) -> Path:
    from pythonfmu import FmuBuilder  # build-time dependency only

    pkg = private_name(spec)
    with tempfile.TemporaryDirectory(prefix=f"build_{spec.name}_") as tmp:
        stage = Path(tmp)
        lib = stage / pkg
        for path in bundled_modules(spec.entry):
            dest = lib / path.relative_to(PACKAGE)
            dest.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(path, dest)
        (lib / "__init__.py").write_text(f'"""Library bundled into {spec.name}.fmu."""\n')
        code = spec.entry.read_text()
        (lib / "fmu_entry.py").write_text(re.sub(r"\bmaglev_cosim\b", pkg, code)
                                          + _ENTRY_FOOTER)
        # PythonFMU executes the entry module again at every instantiation: let that be a
        # cached import, not a new class each time (which it would keep: memory per instance)
        script = stage / f"{spec.entry.stem}_{pkg.rsplit('_', 1)[1]}.py"
        script.write_text(_ENTRY.format(pkg=pkg, cls=spec.name))
        docs = None
        if spec.documentation:
            docs = stage / "documentation"
            docs.mkdir()
            for f in spec.documentation:
                shutil.copy2(f, docs / f.name)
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
           str(Path(__file__).parent / "native" / "fmu_shim.c"), "-o", str(dest), "-ldl",
           "-lpthread"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise BuildError(f"compiling the FMU shim failed:\n{proc.stderr}")
    return dest


def _install_shim(fmu: Path, model: str) -> None:
    """Put the shim in front of PythonFMU's library: binaries/linux64/<model>.so is the
    shim, PythonFMU's library becomes binaries/linux64/pythonfmu-export.so.  Only what
    was built and tested here is shipped: PythonFMU's own Windows DLL (without the shim
    and the fixes) is left out.  The archive is rewritten deterministically."""
    ours = f"binaries/linux64/{model}.so"
    with tempfile.TemporaryDirectory() as tmp:
        shim = compile_shim(Path(tmp) / "shim.so")
        entries = []
        with zipfile.ZipFile(fmu) as zin:
            for item in zin.infolist():
                if item.is_dir() or item.filename.startswith("binaries/") and \
                        not item.filename.startswith("binaries/linux64/"):
                    continue
                data = zin.read(item.filename)
                if item.filename == ours:
                    entries.append(("binaries/linux64/pythonfmu-export.so",
                                    patch_pythonfmu_exit(data)))
                    entries.append((ours, shim.read_bytes()))
                else:
                    entries.append((item.filename, data))
        write_zip(fmu, entries)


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
