"""PNG plots of the analyses (matplotlib, Agg backend).

Imported only when a plot is asked for (by the CLI's ``--plot`` and the sweep's plots): matplotlib is
heavy and not needed otherwise.
"""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (after choosing the backend)
import numpy as np  # noqa: E402

from bogie.units import KMH, MM, MRAD  # noqa: E402


def _save(fig, path):
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_curving(results, path, title=""):
    """Wheelset lateral displacement and attack angle versus conicity (Li, thesis, Fig. 3.5, 3.13)."""
    lam = np.array([r.conicity for r in results])
    y = np.array([r.lateral_displacement for r in results]) / MM
    psi = np.array([r.attack_angle for r in results]) / MRAD
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    for i in range(4):
        ax1.plot(lam, y[:, i], marker="o", label=f"wheelset {i + 1}")
        ax2.plot(lam, psi[:, i], marker="o", label=f"wheelset {i + 1}")
    ax1.plot(lam, [r.pure_rolling / MM for r in results], "k--", label="pure rolling line")
    ax1.set_xlabel("conicity [-]"), ax1.set_ylabel("lateral displacement [mm]")
    ax2.set_xlabel("conicity [-]"), ax2.set_ylabel("attack angle [mrad]")
    ax1.legend(fontsize=8), ax1.grid(True), ax2.grid(True)
    fig.suptitle(title)
    _save(fig, path)


def plot_transition(results, path, title=""):
    """Wheelset lateral displacement and attack angle along the transition (Li, thesis, Fig. 3.14)."""
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for res in results:
        for i in range(4):
            ax1.plot(res.distance, res.lateral_displacement[:, i] / MM, label=f"w{i + 1}, lambda={res.conicity:g}")
            ax2.plot(res.distance, res.attack_angle[:, i] / MRAD)
    ax1.set_ylabel("lateral displacement [mm]"), ax2.set_ylabel("attack angle [mrad]")
    ax2.set_xlabel("carbody-centre distance [m]")
    ax1.legend(fontsize=7, ncol=2), ax1.grid(True), ax2.grid(True)
    fig.suptitle(title)
    _save(fig, path)


def plot_stability(results, root_locus, path, title=""):
    """Critical speed versus conicity (Fig. 4.4) and a root locus (Fig. 4.1)."""
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    lam = [r.conicity for r in results]
    v = [np.nan if r.critical_speed is None else r.critical_speed / KMH for r in results]
    ax1.plot(lam, v, marker="o")
    ax1.set_xlabel("conicity [-]"), ax1.set_ylabel("critical speed [km/h]"), ax1.grid(True)
    if root_locus is not None:
        ax2.plot(root_locus["speeds"] / KMH, root_locus["real"], ".", ms=2, color="tab:blue")
        ax2.axhline(0, color="k", lw=0.8)
        ax2.set_ylim(max(root_locus["real"].min(), -20), max(2.0, root_locus["real"].max() * 1.1))
        ax2.set_xlabel("speed [km/h]"), ax2.set_ylabel("eigenvalue real part [1/s]")
        ax2.set_title(f"root locus, conicity {root_locus['conicity']:g}", fontsize=9)
        ax2.grid(True)
    fig.suptitle(title)
    _save(fig, path)


def plot_map(cmap, path, title=""):
    """Critical-speed contours over two parameters (Figs 4.8-4.17)."""
    fig, ax = plt.subplots(figsize=(6, 5))
    X, Y = np.meshgrid(cmap.x, cmap.y)
    Z = np.ma.masked_invalid(cmap.critical_speed / KMH)
    cs = ax.contourf(X, Y, Z, levels=12)
    fig.colorbar(cs, ax=ax, label="critical speed [km/h]")
    if cmap.x.min() > 0 and cmap.x.max() / cmap.x.min() > 50:
        ax.set_xscale("log")
    if cmap.y.min() > 0 and cmap.y.max() / cmap.y.min() > 50:
        ax.set_yscale("log")
    ax.set_xlabel(cmap.x_name), ax.set_ylabel(cmap.y_name)
    ax.set_title(title, fontsize=9)
    _save(fig, path)


def plot_ride(results, path, title=""):
    """Acceleration PSDs at A, C, E and stroke PSDs (Li, thesis, Fig. 5.5)."""
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    for res in results:
        for point in ("A", "C", "E"):
            ax1.loglog(res.f, res.acceleration_psd[point], label=f"{point}, {res.speed / KMH:g} km/h, lambda={res.conicity:g}")
        for name, psd in res.stroke_psd.items():
            ax2.loglog(res.f, psd, label=name)
    ax1.set_xlabel("frequency [Hz]"), ax1.set_ylabel("acceleration PSD [(m/s^2)^2/Hz]")
    ax2.set_xlabel("frequency [Hz]"), ax2.set_ylabel("stroke PSD [m^2/Hz]")
    ax1.legend(fontsize=7), ax2.legend(fontsize=7), ax1.grid(True, which="both"), ax2.grid(True, which="both")
    fig.suptitle(title)
    _save(fig, path)


def plot_bifurcation(results, path, title=""):
    """Bifurcation diagram: limit-cycle amplitude [mm] against speed [km/h], one curve per result.

    The stages on which the cycle persisted form the branch; the nonlinear (solid) and linear (dashed)
    critical speeds are marked, and the amplitude floor's speed (dotted) where it differs. ``results`` is a
    BifurcationResult or a list of them.
    """
    if not isinstance(results, (list, tuple)):
        results = [results]
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for k, r in enumerate(results):
        color = f"C{k}"
        v, a = r.branch()
        label = f"{r.vehicle}, lambda = {r.conicity:g}, mu = {r.friction:g}"
        ax.plot(v / KMH, a / MM, "o-", color=color, label=label)
        if r.nonlinear_critical_speed is not None:
            ax.axvline(r.nonlinear_critical_speed / KMH, color=color, lw=1)
        if r.linear_critical_speed is not None:
            ax.axvline(r.linear_critical_speed / KMH, color=color, lw=1, ls="--")
        if r.floor_speed is not None and r.floor_speed != r.nonlinear_critical_speed:
            ax.axvline(r.floor_speed / KMH, color=color, lw=1, ls=":")
        ax.plot([], [], color="k", lw=1, label="nonlinear critical speed" if k == 0 else None)
        ax.plot([], [], color="k", lw=1, ls="--", label="linear critical speed" if k == 0 else None)
    ax.set_xlabel("speed [km/h]")
    ax.set_ylabel("limit-cycle amplitude (largest wheelset) [mm]")
    ax.grid(True)
    ax.legend(fontsize=8)
    ax.set_title(title)
    _save(fig, path)
    return path

