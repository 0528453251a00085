"""What a run of the vehicle records, and the summary of a lift (the paper's test)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

GAPS = [f"Plant.gap[{n}]" for n in range(1, 5)]
CURRENTS = [f"Plant.i[{n}]" for n in range(1, 5)]
VOLTAGES = [f"CurrentLoop.v[{n}]" for n in range(1, 5)]

# what every run of the vehicle records (and writes to its CSV), in this order after
# `time`; a scenario may add columns
LIFT_RECORD = (
    ["Plant.z", "Plant.alpha", "Plant.beta", "Controller.z_ref",
     "Controller.i_z", "Controller.i_alpha", "Controller.i_beta"]
    + GAPS + CURRENTS + VOLTAGES
    + [f"Controller.i_ref[{n}]" for n in range(1, 5)]
    + [f"Plant.contact[{n}]" for n in range(1, 5)]
)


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
    """Metrics of a lift from the recorded columns (LIFT_RECORD names): on the mean of the
    four gaps (a rail offset moves the body, not the gaps)."""
    t = data["time"]
    z = (data[GAPS[0]] + data[GAPS[1]] + data[GAPS[2]] + data[GAPS[3]]) / 4.0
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
