"""Names of a system's connectors and parameters on an FMU that names them otherwise.

A mapping takes a component's connector or parameter name (as the SSP has it) to the
FMU's variable name.  It can be given (a file of ``system_name = "fmu_name"`` lines,
TOML, or ``--map NAME=FMUNAME`` pairs) or proposed for the common conventions of
other tools (`propose`):

- exact, then case-insensitive;
- 0-based vector elements, as FMI Kit's grtfmi target writes them: ``u[1]`` -> ``u[0]``;
- Simulink Coder flattening: ``u[1]`` -> ``u_1_`` (1-based) or ``u_0_`` (0-based);
- tunable parameters under ``Parameters.``: ``Kp`` -> ``Parameters.Kp``;
- a top-level bus: ``u[1]`` -> ``In.u[1]`` (any one prefix ``X.`` the FMU uses).

Generic: nothing here knows any model.
"""

from __future__ import annotations

import re
import tomllib
from collections.abc import Iterable, Mapping
from pathlib import Path

from ..errors import SettingsError

_INDEXED = re.compile(r"^(?P<base>.+)\[(?P<k>\d+)\]$")


def _candidates(name: str, parameter: bool, zero_based: set[str]) -> list[tuple[str, str]]:
    """(FMU name, the convention) to try for a system name, most likely first: a vector
    the FMU numbers from 0 (it has element 0) is mapped 0-based before anything else."""
    m = _INDEXED.match(name)
    if m:
        base, k = m["base"], int(m["k"])
        one = [(name, "same name"), (f"{base}_{k}_", "_n_ flattening")]
        zero = [(f"{base}[{k - 1}]", "0-based index"),
                (f"{base}_{k - 1}_", "0-based _n_ flattening")]
        out = zero + one if base in zero_based else one + zero
    else:
        out = [(name, "same name")]
    if parameter:
        out += [(f"Parameters.{c}", f"Parameters. prefix, {why}") for c, why in list(out)]
    return out


def _zero_based(fmu_names: list[str]) -> set[str]:
    """Vector names the FMU numbers from 0 (with or without a bus prefix)."""
    out = set()
    for n in fmu_names:
        tail = n.split(".", 1)[1] if "." in n else n
        for candidate in (n, tail):
            m = re.match(r"^(.+?)(\[0\]|_0_)$", candidate)
            if m:
                out.add(m.group(1))
    return out


def propose(names: Iterable[str], parameters: Iterable[str],
            fmu_names: Iterable[str]) -> dict[str, tuple[str, str]]:
    """For each system name the FMU variable it most likely is, with the convention used:
    {system name: (FMU name, convention)}; names with no match are left out.  An FMU
    name is given to one system name at most."""
    fmu = list(fmu_names)
    exact = set(fmu)
    lower: dict[str, list[str]] = {}
    for n in fmu:
        lower.setdefault(n.lower(), []).append(n)
    prefixes = {n.split(".", 1)[0] for n in fmu if "." in n and not n.startswith("Parameters.")}
    params = set(parameters)
    zero = _zero_based(fmu)
    out: dict[str, tuple[str, str]] = {}
    taken: set[str] = set()
    for name in list(names) + [p for p in params if p not in names]:
        for cand, why in _candidates(name, name in params, zero):
            hit = None
            if cand in exact:
                hit = cand
            elif len(lower.get(cand.lower(), [])) == 1:
                hit, why = lower[cand.lower()][0], f"{why}, other case"
            else:
                bus = [f"{p}.{cand}" for p in prefixes if f"{p}.{cand}" in exact]
                if len(bus) == 1:
                    hit, why = bus[0], f"{why}, bus {bus[0].split('.', 1)[0]}"
            if hit is not None and hit not in taken:
                out[name] = (hit, why)
                taken.add(hit)
                break
    return out


def parse_pairs(items: Iterable[str]) -> dict[str, str]:
    """``NAME=FMUNAME`` pairs (the command line's --map)."""
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key or not value:
            raise SettingsError(f"--map {item!r}: write SYSTEM_NAME=FMU_NAME (or --map auto, "
                                "or --map FILE.toml)")
        out[key] = value
    return out


def read_file(path: str | Path) -> dict[str, str]:
    """A mapping file: TOML ``"system_name" = "fmu_name"`` lines."""
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text())
    except OSError as exc:
        raise SettingsError(f"mapping file {path}: cannot read it ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise SettingsError(f"mapping file {path}: not valid TOML: {exc}") from None
    bad = {k: v for k, v in doc.items() if not isinstance(v, str)}
    if bad:
        k = next(iter(bad))
        raise SettingsError(f"mapping file {path}: {k} = {bad[k]!r} is not a variable name")
    return dict(doc)


def check(mapping: Mapping[str, str], fmu_names: Iterable[str], what: str) -> None:
    """Every target is a variable of the FMU, and none is used twice."""
    names = set(fmu_names)
    missing = [f"{k} -> {v}" for k, v in mapping.items() if v not in names]
    if missing:
        raise SettingsError(f"{what}: the mapping names variables the FMU does not have: "
                            + ", ".join(missing))
    seen: dict[str, str] = {}
    for k, v in mapping.items():
        if v in seen:
            raise SettingsError(f"{what}: {seen[v]} and {k} are both mapped to {v}")
        seen[v] = k
