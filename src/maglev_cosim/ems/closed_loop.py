"""The three plain blocks in a closed loop, without FMI, on an integer-tick schedule.

The reference the co-simulation is checked against, and a way to run scenarios
without building FMUs.  Its schedule and transfer rule are the orchestrator's
default ones, written out plainly: a base tick; per block a step of a whole
number of ticks; a block's output is published at the end of the step that
produced it; at each tick the blocks due to step take their inputs from the
published outputs, then step.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ..model.controller import Controller
from ..model.current_loop import CurrentLoop
from ..model.plant import Plant
from ..model.sampling import SampledBlock
from .system import BASE_STEP, CONNECTIONS, INTERFACES, ticks

MODELS = {"Plant": Plant, "Controller": Controller, "CurrentLoop": CurrentLoop}


@dataclass
class Schedule:
    base_step: float = BASE_STEP  # s
    ticks: dict[str, int] = field(default_factory=ticks)


def make_blocks(parameters: dict[str, dict[str, float]] | None = None) -> dict:
    parameters = parameters or {}
    return {name: model(parameters.get(name)) for name, model in MODELS.items()}


def simulate(stop_time: float, parameters: dict[str, dict[str, float]] | None = None,
             schedule: Schedule | None = None, inputs: dict[str, float] | None = None,
             record_every: int = 1) -> dict[str, list[float]]:
    """Run the closed loop; returns {"time": [...], "Block.var": [...]} sampled every
    `record_every` base ticks, all outputs of all blocks.

    `inputs` sets unconnected inputs as {"Block.var": value} (e.g. "Controller.z_cmd").
    """
    schedule = schedule or Schedule()
    blocks = make_blocks(parameters)
    for key, value in (inputs or {}).items():
        name, var = key.split(".", 1)
        blk = blocks[name]
        blk.u[[v.name for v in INTERFACES[name].inputs].index(var)] = value
    in_idx = {n: {v.name: k for k, v in enumerate(INTERFACES[n].inputs)} for n in blocks}
    out_idx = {n: {v.name: k for k, v in enumerate(INTERFACES[n].outputs)} for n in blocks}
    wires = [(blocks[dst].u, in_idx[dst][di], src, out_idx[src][so])
             for src, so, dst, di in CONNECTIONS]
    by_dst = {n: [w for w in wires if w[0] is blocks[n].u] for n in blocks}
    # initial exchange, so every block starts from its sources' initial outputs
    outs = {n: b.outputs() for n, b in blocks.items()}
    for u, k, src, j in wires:
        u[k] = outs[src][j]
    for b in blocks.values():  # the sampled blocks start from their initial inputs
        if isinstance(b, SampledBlock):
            b.reset()
    names = [f"{n}.{v.name}" for n in blocks for v in INTERFACES[n].outputs
             if v.name != "steps"]
    rec: dict[str, list[float]] = {"time": [], **{k: [] for k in names}}
    n_ticks = round(stop_time / schedule.base_step)
    pub = {n: list(b.outputs()) for n, b in blocks.items()}
    for tick in range(n_ticks + 1):
        due = [n for n in blocks if tick % schedule.ticks[n] == 0]
        for n in due:  # the step that ended now is published now
            pub[n] = list(blocks[n].outputs())
        if tick % record_every == 0:
            rec["time"].append(tick * schedule.base_step)
            for n in blocks:
                for v, y in zip(INTERFACES[n].outputs, pub[n], strict=True):
                    if v.name != "steps":  # the FMU wrapper's counter
                        rec[f"{n}.{v.name}"].append(y)
        if tick == n_ticks:
            break
        for n in due:
            for u, k, src, j in by_dst[n]:
                u[k] = pub[src][j]
        t = tick * schedule.base_step
        for n in due:
            blocks[n].step(t, schedule.ticks[n] * schedule.base_step)
    return rec
