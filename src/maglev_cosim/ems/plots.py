"""Figures of a run: the paper's Figure 6, and any recorded variables."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .lift import CURRENTS, GAPS


def plot_figure6(data: np.ndarray, path: str | Path, title: str = "") -> Path:
    """The four panels of the paper's Figure 6."""
    plt = _pyplot()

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


def _pyplot():  # noqa: ANN202 - matplotlib's module
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_columns(data: np.ndarray, names: list[str], path: str | Path,
                 title: str = "") -> Path:
    """Each named column against time, in one panel."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(10, 5))
    for n in names:
        ax.plot(data["time"], data[n], label=n)
    ax.set_xlabel("time [s]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")
    ax.set_title(title)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_overlay(runs: dict[str, np.ndarray], path: str | Path, title: str = "") -> Path:
    """The mean gap, the gap reference and the coil currents of several runs, overlaid."""
    plt = _pyplot()
    fig, ax = plt.subplots(2, 1, figsize=(10, 7), sharex=True)
    for k, (label, d) in enumerate(runs.items()):
        color = f"C{k}"
        gap = sum(d[g] for g in GAPS) / 4.0
        ax[0].plot(d["time"], gap * 1e3, color=color, label=f"{label}: mean gap")
        if "Controller.z_ref" in d.dtype.names:
            ax[0].plot(d["time"], d["Controller.z_ref"] * 1e3, "--", color=color, lw=0.8,
                       label=f"{label}: z_ref")
        for n, name in enumerate(CURRENTS):
            ax[1].plot(d["time"], d[name], color=color, lw=0.8,
                       label=f"{label}" if n == 0 else None)
    ax[0].set_ylabel("gap [mm]")
    ax[0].invert_yaxis()
    ax[1].set_ylabel("coil currents [A]")
    ax[1].set_xlabel("time [s]")
    for a in ax:
        a.grid(True, alpha=0.3)
        a.legend(fontsize="small")
    fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
