"""Plots of a co-simulation run, from its results.csv."""
from __future__ import annotations

import csv
from pathlib import Path

import numpy as np


def read_results(csv_path) -> dict:
    """Columns of a results.csv as float arrays, keyed by 'component.variable' (and 'time')."""
    with open(csv_path, newline="") as fh:
        reader = csv.reader(fh)
        header = next(reader)
        rows = [r for r in reader if len(r) == len(header)]
    data = np.array(rows, dtype=float) if rows else np.zeros((0, len(header)))
    return {name: data[:, i] for i, name in enumerate(header)}


#: The files :func:`plot_run` writes (a rerun with ``--overwrite`` removes them first).
PLOT_FILES = ("wheelsets.png", "attack_angles.png", "levers.png", "accelerations.png", "flange.png")


def flange_contact_intervals(d: dict) -> list:
    """The (start, end) positions of the runs of rows with any wheelset in flange contact, in the plots' abscissa
    (distance when recorded, else time); ``[]`` without the ``vehicle.flange_contact_w*`` columns.

    A row starts or continues an interval when any ``flange_contact`` column is nonzero; the interval ends at
    the next row without contact (or at the last row).
    """
    flags = [d[k] for k in sorted(d) if k.startswith("vehicle.flange_contact_")]
    if not flags or not len(flags[0]):
        return []
    x = d.get("vehicle.distance", d["time"])
    on = np.any(np.array(flags) != 0, axis=0)
    edges = np.flatnonzero(np.diff(np.concatenate(([0], on.astype(int), [0]))))
    starts, ends = edges[0::2], edges[1::2]  # ends: the first row after each run
    return [(float(x[a]), float(x[min(b, len(x) - 1)])) for a, b in zip(starts, ends)]


def _shade_flange_contact(ax, intervals):
    for k, (a, b) in enumerate(intervals):
        ax.axvspan(a, b, color="orange", alpha=0.3, lw=0, label="flange contact (any wheelset)" if k == 0 else None)


def plot_run(csv_path, out_dir, flange_clearance=0.005, nadal_limit=None) -> list:
    """Write wheelsets.png, attack_angles.png, levers.png, accelerations.png and flange.png; returns their paths.

    The intervals with any wheelset in flange contact (the ``flange_contact_w*`` outputs) are shaded on the
    wheelset, attack-angle and flange plots; flange.png shows the flange forces [kN] and the derailment
    quotients Y/Q of the wheelsets with ``nadal_limit`` [-] (the run summary's ``nadal_limit``) as a line (a run
    without those outputs writes it with what it has).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = read_results(csv_path)
    out_dir = Path(out_dir)
    x = d.get("vehicle.distance", d["time"])
    xlabel = "distance [m]" if "vehicle.distance" in d else "time [s]"
    paths = []

    def save(fig, name):
        fig.tight_layout()
        p = out_dir / name
        fig.savefig(p, dpi=100)
        plt.close(fig)
        paths.append(p)

    if "vehicle.flange_margin_w1" in d and len(d["time"]):  # the vehicle's own clearance (its --set included)
        flange_clearance = float(d["vehicle.flange_margin_w1"][0] + abs(d["vehicle.lateral_displacement_w1"][0]))
    contact = flange_contact_intervals(d)
    fig, ax = plt.subplots(figsize=(10, 4))
    _shade_flange_contact(ax, contact)
    for i in range(1, 5):
        key = f"vehicle.lateral_displacement_w{i}"
        if key in d:
            ax.plot(x, d[key] * 1e3, lw=0.8, label=f"wheelset {i}")
    for sgn in (1, -1):
        ax.axhline(sgn * flange_clearance * 1e3, color="r", ls="--", lw=1,
                   label="flange clearance" if sgn > 0 else None)
    ax.set_xlabel(xlabel), ax.set_ylabel("lateral displacement from track centre [mm]"), ax.grid(True)
    ax.legend(fontsize=8, ncol=5)
    save(fig, "wheelsets.png")

    fig, ax = plt.subplots(figsize=(10, 4))
    _shade_flange_contact(ax, contact)
    for i in range(1, 5):
        key = f"vehicle.attack_angle_w{i}"
        if key in d:
            ax.plot(x, d[key] * 1e3, lw=0.8, label=f"wheelset {i}")
    ax.set_xlabel(xlabel), ax.set_ylabel("attack angle [mrad]"), ax.grid(True), ax.legend(fontsize=8, ncol=4)
    save(fig, "attack_angles.png")

    fig, ax = plt.subplots(figsize=(10, 4))
    ax2 = ax.twinx()
    for i in range(1, 5):
        key = f"vehicle.lever_angle_L{i}"
        if key in d and np.any(d[key] != 0):
            ax.plot(x, d[key] * 1e3, lw=0.9, label=f"lever L{i}")
            st = d.get(f"vehicle.jointB_state_L{i}")
            if st is not None:
                ax2.step(x, st, where="post", lw=0.8, ls=":", label=f"joint B L{i}")
    ax.set_xlabel(xlabel), ax.set_ylabel("lever angle psi_L [mrad]"), ax.grid(True)
    ax2.set_ylabel("joint B: 0 free, 1 restoring, 2 locked"), ax2.set_ylim(-0.2, 2.2)
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, fontsize=8, ncol=4)
    save(fig, "levers.png")

    fig, ax = plt.subplots(figsize=(10, 4))
    for p in "ACE":
        key = f"vehicle.acceleration_{p}"
        if key in d:
            ax.plot(x, d[key], lw=0.6, label=f"point {p}")
    ax.set_xlabel(xlabel), ax.set_ylabel("carbody lateral acceleration [m/s^2]"), ax.grid(True)
    ax.legend(fontsize=8)
    save(fig, "accelerations.png")

    fig, (ax, axq) = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    for a in (ax, axq):
        _shade_flange_contact(a, contact)
    for i in range(1, 5):
        key = f"vehicle.flange_force_w{i}"
        if key in d:
            ax.plot(x, d[key] / 1e3, lw=0.8, label=f"wheelset {i}")
        key = f"vehicle.derailment_quotient_w{i}"
        if key in d:
            axq.plot(x, d[key], lw=0.8, label=f"wheelset {i}")
    ax.set_ylabel("flange force [kN]"), ax.grid(True)
    if nadal_limit is not None:
        axq.axhline(nadal_limit, color="r", ls="--", lw=1, label=f"Nadal limit {nadal_limit:.3f}")
    axq.set_xlabel(xlabel), axq.set_ylabel("derailment quotient Y/Q [-]"), axq.grid(True)
    for a in (ax, axq):
        if a.get_legend_handles_labels()[0]:
            a.legend(fontsize=8, ncol=5)
    save(fig, "flange.png")
    return paths
