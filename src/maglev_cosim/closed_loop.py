"""The three plain blocks in a closed loop, without FMI, on an integer-tick schedule.

Used as the reference the co-simulation is checked against, and to run scenarios
without building FMUs.  The schedule is the multi-rate one of the system: a base
tick, and per block a step of a whole number of ticks.  At each tick, every block
whose step starts there first reads its connected inputs from the outputs the
others show at that instant (outputs as they were before any block is stepped at
this tick), then all due blocks step.  With this "all read, then all step" rule
every connection has a delay of one step of the receiving block's source, the
same whatever the order of the blocks.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .controller import Controller
from .current_loop import CurrentLoop
from .interface import BLOCKS, CONNECTIONS
from .plant import Plant


@dataclass
class Schedule:
    base_step: float = 5e-5  # s
    ticks: dict[str, int] = field(
        default_factory=lambda: {"Plant": 1, "CurrentLoop": 1, "Controller": 4})


def make_blocks(parameters: dict[str, dict[str, float]] | None = None) -> dict:
    parameters = parameters or {}
    return {"Plant": Plant(parameters.get("Plant")),
            "Controller": Controller(parameters.get("Controller")),
            "CurrentLoop": CurrentLoop(parameters.get("CurrentLoop"))}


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
        blk.u[[v.name for v in BLOCKS[name].inputs].index(var)] = value
    in_idx = {n: {v.name: k for k, v in enumerate(BLOCKS[n].inputs)} for n in blocks}
    out_idx = {n: {v.name: k for k, v in enumerate(BLOCKS[n].outputs)} for n in blocks}
    wires = [(blocks[dst].u, in_idx[dst][di], src, out_idx[src][so])
             for src, so, dst, di in CONNECTIONS]
    by_dst = {n: [w for w in wires if w[0] is blocks[n].u] for n in blocks}
    # initial exchange, so every block starts from its sources' initial outputs
    outs = {n: b.outputs() for n, b in blocks.items()}
    for u, k, src, j in wires:
        u[k] = outs[src][j]
    for n in ("Controller", "CurrentLoop"):
        blocks[n].reset()
    names = [f"{n}.{v.name}" for n in blocks for v in BLOCKS[n].outputs if v.name != "steps"]
    rec: dict[str, list[float]] = {"time": [], **{k: [] for k in names}}

    def record(tick: int) -> None:
        rec["time"].append(tick * schedule.base_step)
        for n, b in blocks.items():
            for v, y in zip(BLOCKS[n].outputs, b.outputs(), strict=False):
                rec[f"{n}.{v.name}"].append(y)

    n_ticks = round(stop_time / schedule.base_step)
    for tick in range(n_ticks):
        if tick % record_every == 0:
            record(tick)
        due = [n for n in blocks if tick % schedule.ticks[n] == 0]
        outs = {n: b.outputs() for n, b in blocks.items()}
        for n in due:
            for u, k, src, j in by_dst[n]:
                u[k] = outs[src][j]
        t = tick * schedule.base_step
        for n in due:
            dt = schedule.ticks[n] * schedule.base_step
            blocks[n].step(t, dt)
    if n_ticks % record_every == 0:
        record(n_ticks)
    return rec
