"""Scenarios on the built SSP, their metrics and the Figure 6 plot."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .system import STOP_TIME

GAPS = [f"Plant.gap[{n}]" for n in range(1, 5)]
CURRENTS = [f"Plant.i[{n}]" for n in range(1, 5)]
VOLTAGES = [f"CurrentLoop.v[{n}]" for n in range(1, 5)]

# what a lift run records (and writes to its CSV), in this order after `time`
LIFT_RECORD = (
    ["Plant.z", "Plant.alpha", "Plant.beta", "Controller.z_ref",
     "Controller.i_z", "Controller.i_alpha", "Controller.i_beta"]
    + GAPS + CURRENTS + VOLTAGES
    + [f"Controller.i_ref[{n}]" for n in range(1, 5)]
    + [f"Plant.contact[{n}]" for n in range(1, 5)]
)


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    stop_time: float
    overrides: dict[str, float]


SCENARIOS = {
    "lift": Scenario(
        "lift", "The paper's test (Figure 6): rest on the skids at 11 mm with the coils off, "
        "command 5 mm at t = 0 through the prefilter, 1.5 s", STOP_TIME, {}),
}


@dataclass(frozen=True)
class LiftMetrics:
    target: float  # m
    start: float  # m
    overshoot: float  # m beyond the target (toward the rail)
    settling_time: float | None  # s to stay within 2 % of the travel
    final_gap: float  # m
    final_currents: tuple[float, ...]  # A
    final_alpha: float
    final_beta: float
    peak_current: float  # A
    peak_voltage: float  # V, magnitude
    min_gap: float  # m, over the four magnets

    def text(self) -> str:
        st = "not settled" if self.settling_time is None else f"{self.settling_time:.3f} s"
        return "\n".join([
            f"lift {self.start * 1e3:.2f} mm -> {self.target * 1e3:.2f} mm",
            f"  overshoot      {self.overshoot * 1e3:.4f} mm",
            f"  settling time  {st} (within +/-{0.02 * abs(self.start - self.target) * 1e3:.2f}"
            " mm)",
            f"  final gap      {self.final_gap * 1e3:.5f} mm, alpha {self.final_alpha:.2e} rad,"
            f" beta {self.final_beta:.2e} rad",
            "  final currents " + ", ".join(f"{i:.4f}" for i in self.final_currents) + " A",
            f"  peak current   {self.peak_current:.3f} A",
            f"  peak voltage   {self.peak_voltage:.1f} V",
        ])


def lift_metrics(data: np.ndarray, target: float) -> LiftMetrics:
    """Metrics of a lift from the recorded columns (LIFT_RECORD names)."""
    t, z = data["time"], data["Plant.z"]
    band = 0.02 * abs(z[0] - target)
    outside = np.nonzero(np.abs(z - target) > band)[0]
    if outside.size == 0:
        settle = 0.0
    elif outside[-1] == len(z) - 1:
        settle = None
    else:
        settle = float(t[outside[-1] + 1] - t[0])
    over = max(0.0, float(target - z.min() if z[0] > target else z.max() - target))
    volts = [n for n in VOLTAGES if n in data.dtype.names]
    return LiftMetrics(
        target=target, start=float(z[0]), overshoot=over, settling_time=settle,
        final_gap=float(z[-1]),
        final_currents=tuple(float(data[n][-1]) for n in CURRENTS),
        final_alpha=float(data["Plant.alpha"][-1]), final_beta=float(data["Plant.beta"][-1]),
        peak_current=float(max(data[n].max() for n in CURRENTS)),
        peak_voltage=float(max(np.abs(data[n]).max() for n in volts)) if volts else float("nan"),
        min_gap=float(min(data[n].min() for n in GAPS)),
    )


def plot_figure6(data: np.ndarray, path: str | Path, title: str = "") -> Path:
    """The four panels of the paper's Figure 6."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = data["time"]
    fig, ax = plt.subplots(2, 2, figsize=(11, 7.5), sharex=True)
    a = ax[0, 0]
    a.plot(t, data["Plant.z"] * 1e3, label="z")
    if "Controller.z_ref" in data.dtype.names:
        a.plot(t, data["Controller.z_ref"] * 1e3, "--", label="z_ref (prefiltered)")
    a.set_ylabel("z [mm]")
    a.invert_yaxis()
    a2 = a.twinx()
    a2.plot(t, data["Plant.alpha"] * 1e3, color="tab:red", label="alpha")
    a2.plot(t, data["Plant.beta"] * 1e3, color="tab:green", label="beta")
    a2.set_ylabel("alpha, beta [mrad]")
    a.set_title("(a) displacement, q coordinates")
    lines = a.get_legend_handles_labels()
    lines2 = a2.get_legend_handles_labels()
    a.legend(lines[0] + lines2[0], lines[1] + lines2[1], loc="center right")
    b = ax[0, 1]
    for m in ("i_z", "i_alpha", "i_beta"):
        b.plot(t, data[f"Controller.{m}"], label=m)
    b.set_ylabel("mode control current [A]")
    b.set_title("(b) current, q coordinates")
    b.legend()
    c = ax[1, 0]
    for n, name in enumerate(GAPS, 1):
        c.plot(t, data[name] * 1e3, label=f"gap {n}")
    c.set_ylabel("gap [mm]")
    c.invert_yaxis()
    c.set_title("(c) displacement, q_B coordinates")
    c.legend()
    d = ax[1, 1]
    for n, name in enumerate(CURRENTS, 1):
        d.plot(t, data[name], label=f"i {n}")
    d.set_ylabel("coil current [A]")
    d.set_title("(d) current, q_B coordinates")
    d.legend()
    for x in ax[1]:
        x.set_xlabel("time [s]")
    for x in ax.flat:
        x.grid(True, alpha=0.3)
    fig.suptitle(title or "Lift from 11 mm to 5 mm (paper Figure 6)")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
