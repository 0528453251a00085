"""A native twin's C model (src/maglev_cosim/model/<block>.c, see fmi/native/model.h)
compiled on its own and driven through ctypes with the Python model's protocol
(`u`, `reset`, `start`, `step`, `outputs`, `set_parameter`), so that tests can run it
side by side with the Python model, without the FMI layer.
"""

from __future__ import annotations

import ctypes
import hashlib
import subprocess
import tempfile
from pathlib import Path

from maglev_cosim.errors import ModelError
from maglev_cosim.fmi.native_header import header
from maglev_cosim.model.declaration import BlockInterface, check_parameters

ROOT = Path(__file__).resolve().parents[1]
NATIVE = ROOT / "src" / "maglev_cosim" / "fmi" / "native"
MODEL = ROOT / "src" / "maglev_cosim" / "model"
CFLAGS = ["-O2", "-ffp-contract=off", "-fno-fast-math", "-std=c11", "-Wall", "-Wextra",
          "-Werror", "-fPIC", "-shared"]
_BUILD = Path(tempfile.gettempdir()) / "maglev-native-models"
_WHY = 4096


def compile_model(block: BlockInterface, sources: list[str]) -> Path:
    """The block's model sources (file names in src/maglev_cosim/model/) as a shared
    library, rebuilt when they or the declaration change."""
    text = header(block, "{native-model-test}")
    paths = [MODEL / s for s in sources]
    digest = hashlib.sha256(text.encode() + b"".join(
        p.read_bytes() for p in paths + sorted(NATIVE.glob("*.h")) + sorted(MODEL.glob("*.h"))
    )).hexdigest()[:16]
    out = _BUILD / f"{block.name}-{digest}"
    lib = out / f"lib{block.name}.so"
    if not lib.exists():
        out.mkdir(parents=True, exist_ok=True)
        (out / f"{block.name}_vars.h").write_text(text)
        subprocess.run(["gcc", *CFLAGS, f'-DMODEL_VARS_HEADER="{block.name}_vars.h"',
                        f"-I{out}", f"-I{NATIVE}", f"-I{MODEL}", *map(str, paths),
                        "-o", str(lib), "-lm"], check=True, capture_output=True, text=True)
    return lib


def step_both(py, c, t: float, dt: float) -> str | None:
    """One step of the Python model and of its C twin: both fail with the same text (which
    is returned) or neither does (None)."""
    err = []
    for m in (py, c):
        try:
            m.step(t, dt)
            err.append(None)
        except ModelError as exc:
            err.append(str(exc))
    assert err[0] == err[1]
    return err[0]


class NativeModel:
    """The C model with the Python model's protocol: set `u[k]`, call `step`, read
    `outputs()`.  Errors raise ModelError with the model's text."""

    def __init__(self, block: BlockInterface, lib: Path,
                 parameters: dict[str, float] | None = None) -> None:
        self.block = block
        self.p = check_parameters(block, dict(parameters or {}))
        self._dll = ctypes.CDLL(str(lib))
        size = ctypes.c_size_t.in_dll(self._dll, "MODEL_SIZE").value
        self._m = ctypes.create_string_buffer(size)
        self._pv = (ctypes.c_double * len(block.parameters))(
            *[float(self.p[v.name]) for v in block.parameters])
        self.u = [v.start for v in block.inputs]
        self._uv = (ctypes.c_double * max(1, len(block.inputs)))()
        self._yv = (ctypes.c_double * len(block.outputs))()
        self._why = ctypes.create_string_buffer(_WHY)
        for name in ("model_init", "model_restart", "model_outputs", "model_step",
                     "model_set_parameter"):
            getattr(self._dll, name).restype = ctypes.c_int
        self._call("model_init", self._pv, self._in())

    def _in(self) -> object:
        for k, x in enumerate(self.u):
            self._uv[k] = x
        return self._uv

    def _call(self, name: str, *args: object) -> None:
        st = getattr(self._dll, name)(self._m, *args, self._why, ctypes.c_size_t(_WHY))
        if st != 0:
            raise ModelError(self._why.value.decode())

    def restart(self, t0: float = 0.0) -> None:
        """The wrapper's reset() + start(t0)."""
        self._call("model_restart", self._in(), ctypes.c_double(t0))

    def step(self, t: float, dt: float) -> None:
        self._call("model_step", self._in(), ctypes.c_double(t), ctypes.c_double(dt))

    def outputs(self) -> list[float]:
        self._call("model_outputs", self._in(), self._yv)
        return list(self._yv)

    def set_parameter(self, name: str, value: float) -> None:
        self._call("model_set_parameter", ctypes.c_int(self.block.slot("parameter", name)),
                   ctypes.c_double(value))
        self.p[name] = value

    def get_state(self) -> bytes:
        return self._m.raw

    def set_state(self, state: bytes) -> None:
        ctypes.memmove(self._m, state, len(state))
