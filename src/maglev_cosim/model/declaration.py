"""Declaring a block's variables: the one source of names, units, causality,
variability, start values, ranges, descriptions and direct dependencies.

The plain models find their signals here by name (`BlockInterface.slots`), the
FMU wrapper registers them, the model descriptions and SSP connectors are
written from them, and the tests read them.  Standard library only (bundled).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

from ..errors import ParameterError

PARAMETER = "parameter"
INPUT = "input"
OUTPUT = "output"

N_MAGNETS = 4


@dataclass(frozen=True)
class Variable:
    """One scalar FMI variable of a block."""

    name: str
    causality: str  # parameter | input | output
    variability: str  # fixed | tunable | continuous | discrete
    unit: str
    description: str
    start: float = 0.0
    type: str = "Real"  # Real | Integer
    min: float | None = None
    max: float | None = None
    # min is exclusive (a strictly positive quantity); FMI's own min is inclusive
    min_exclusive: bool = False
    # for outputs: names of the inputs this output depends on directly ...
    depends: tuple[str, ...] = ()
    # ... and the FMI dependenciesKind of each ("constant": the output is that input
    # plus terms of other variables, a unit sensitivity; "dependent": anything else)
    depends_kind: tuple[str, ...] = ()
    # for outputs: the inputs this output depends on during initialization, where they
    # differ from `depends` (None: the same)
    initial_depends: tuple[str, ...] | None = None

    def check(self, value: float) -> str | None:
        """Return why `value` is not acceptable for this variable, or None."""
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            return f"is not a number ({value!r})"
        if not math.isfinite(value):
            return f"= {value!r} is not finite"
        if self.type == "Integer" and value != int(value):
            return f"= {value!r} is not a whole number"
        if self.min is not None:
            if self.min_exclusive and not value > self.min:
                return f"= {value!r} must be > {self.min!r} {self.unit}".rstrip()
            if not self.min_exclusive and value < self.min:
                return f"= {value!r} must be >= {self.min!r} {self.unit}".rstrip()
        if self.max is not None and value > self.max:
            return f"= {value!r} must be <= {self.max!r} {self.unit}".rstrip()
        return None

    def dependency_kinds(self) -> tuple[str, ...]:
        return self.depends_kind or ("dependent",) * len(self.depends)

    def initial_dependencies(self) -> tuple[str, ...]:
        return self.depends if self.initial_depends is None else self.initial_depends


@dataclass(frozen=True)
class BlockInterface:
    """The variables of one block, in value-reference order."""

    name: str  # FMU model name, e.g. "Plant"
    description: str
    variables: tuple[Variable, ...]
    default_step: float  # natural communication step size [s]
    _index: dict[str, int] = field(init=False, repr=False, compare=False)
    _by_causality: dict[str, dict[str, int]] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        index = {v.name: k for k, v in enumerate(self.variables)}
        if len(index) != len(self.variables):
            raise ValueError(f"{self.name}: duplicate variable names")
        object.__setattr__(self, "_index", index)
        by: dict[str, dict[str, int]] = {PARAMETER: {}, INPUT: {}, OUTPUT: {}}
        for v in self.variables:
            group = by[v.causality]
            group[v.name] = len(group)
        object.__setattr__(self, "_by_causality", by)
        for v in self.outputs:
            for d in v.depends:
                if d not in index or self.variables[index[d]].causality != INPUT:
                    raise ValueError(f"{self.name}.{v.name} depends on unknown input {d!r}")
            if v.depends_kind and len(v.depends_kind) != len(v.depends):
                raise ValueError(f"{self.name}.{v.name}: one dependency kind per dependency")
            for d in v.initial_dependencies():
                if d not in index or self.variables[index[d]].causality != INPUT:
                    raise ValueError(f"{self.name}.{v.name} depends initially on unknown "
                                     f"input {d!r}")

    def __getitem__(self, name: str) -> Variable:
        try:
            return self.variables[self._index[name]]
        except KeyError:
            raise KeyError(f"{self.name} has no variable {name!r}") from None

    def __contains__(self, name: str) -> bool:
        return name in self._index

    def _select(self, causality: str) -> tuple[Variable, ...]:
        return tuple(v for v in self.variables if v.causality == causality)

    @property
    def parameters(self) -> tuple[Variable, ...]:
        return self._select(PARAMETER)

    @property
    def inputs(self) -> tuple[Variable, ...]:
        return self._select(INPUT)

    @property
    def outputs(self) -> tuple[Variable, ...]:
        return self._select(OUTPUT)

    def default_parameters(self) -> dict[str, float]:
        return {v.name: v.start for v in self.parameters}

    def slot(self, causality: str, name: str) -> int:
        """Position of a variable among the block's inputs (or outputs, parameters)."""
        try:
            return self._by_causality[causality][name]
        except KeyError:
            raise KeyError(f"{self.name} has no {causality} {name!r}") from None

    def slots(self, causality: str, names: Iterable[str]) -> tuple[int, ...]:
        """Positions of several inputs (or outputs): how a model finds its signals."""
        return tuple(self.slot(causality, n) for n in names)

    def reordered(self, order: Sequence[str]) -> BlockInterface:
        """The same block with its variables in another order (for tests of the mapping)."""
        if sorted(order) != sorted(self._index):
            raise ValueError(f"{self.name}: a reordering must name every variable once")
        return BlockInterface(self.name, self.description,
                              tuple(self[n] for n in order), self.default_step)


def vector(name: str, causality: str, variability: str, unit: str, description: str,
           n: int = N_MAGNETS, **kwargs: object) -> list[Variable]:
    """Variables name[1..n] (FMI structured naming, 1-based); `{n}` in texts is the index."""
    depends = kwargs.pop("depends", ())
    start = kwargs.pop("start", 0.0)
    out = []
    for k in range(1, n + 1):
        deps = tuple(d.format(n=k) for d in depends)  # type: ignore[union-attr]
        s = start[k - 1] if isinstance(start, (list, tuple)) else start
        out.append(Variable(f"{name}[{k}]", causality, variability, unit,
                            description.format(n=k), start=s, depends=deps, **kwargs))
    return out


def names(name: str, n: int = N_MAGNETS) -> tuple[str, ...]:
    """name[1], ..., name[n]."""
    return tuple(f"{name}[{k}]" for k in range(1, n + 1))


def param(name: str, unit: str, description: str, variability: str = "fixed",
          **kwargs: object) -> Variable:
    return Variable(name, PARAMETER, variability, unit, description, **kwargs)


def check_parameters(block: BlockInterface, values: dict[str, float]) -> dict[str, float]:
    """Full parameter set of `block`: its defaults updated by `values`, each checked.

    Raises ParameterError naming the block, the variable and the value.
    """
    out = block.default_parameters()
    for name, value in values.items():
        if name not in out:
            raise ParameterError(block.name, name, value, "is not a parameter")
        out[name] = value
    for name, value in out.items():
        why = block[name].check(value)
        if why is not None:
            raise ParameterError(block.name, name, value, why)
    return out
