"""Plots of a study's results: line plots for one numeric axis, contour maps for two.

Imported only when plots are written: it loads matplotlib (heavy), with the Agg backend.
"""
from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np

from bogie.analysis.plots import plt
from bogie.studies.schema import INPUTS, Study
from vehicle_fmu.parameters import DERIVED_PARAMETERS, PARAMETER_SPECS, parameter_unit

_REPLICATE = ("seed",)


def _label(name):
    if name in PARAMETER_SPECS or name in DERIVED_PARAMETERS:
        return f"{name} [{parameter_unit(name)}]"
    if name in INPUTS and INPUTS[name][0]:
        return f"{name} [{INPUTS[name][0]}]"
    return name


def _use_log(axis):
    # the plot's scale (not the values): a range axis says its spacing; an explicit list is drawn on a
    # log scale when it spans more than 50x
    if axis.spacing != "values":
        return axis.spacing == "log"
    vals = [float(v) for v in axis.values]
    return min(vals) > 0 and max(vals) / min(vals) > 50


def plot_study(study: Study, rows: list, out_dir) -> list:
    """Line plots (1 numeric axis) or contour maps (2 numeric axes) of the study's plot figures.

    Other axes with a few values become separate lines (1-D) or panels (2-D, up to two such
    axes); a ``seed`` axis is averaged over (lines show the mean and the min-max band). For
    critical speeds, cases stable up to vmax are drawn at vmax. Studies of other shapes get no
    plot. Returns the PNG paths written (``<figure>.png``). A co-simulation study over the communication
    step gets its convergence plot instead (:func:`bogie.studies.convergence.plot_step_convergence`).
    """
    if study.analysis == "cosim" and any(a.name == "step_size" and len(a.values) > 1 for a in study.axes):
        from bogie.studies.convergence import plot_step_convergence

        return plot_step_convergence(study, rows, out_dir)
    numeric = [a for a in study.axes if a.numeric and a.name not in _REPLICATE and len(a.values) > 1]
    replicate = [a for a in study.axes if a.name in _REPLICATE and len(a.values) > 1]
    others = [a for a in study.axes if a not in numeric and a not in replicate and len(a.values) > 1]
    if not numeric or len(numeric) > 2 + 2:
        return []
    if len(numeric) == 1:
        x, y, group = numeric[0], None, others
        if math.prod(len(a.values) for a in group) > 12:
            return []
    else:
        x, y = numeric[0], numeric[1]
        group = numeric[2:] + others
        if len(group) > 2 or any(len(a.values) > 8 for a in group):
            return []
    opts = dict(study.options)
    vmax = opts.get("vmax_kmh")
    paths = []
    for fig_name in study.plots:
        def val(r):
            v = r.get(fig_name)
            if fig_name == "critical_speed_kmh" and r.get("stable") and not r.get("error"):
                return float(vmax)
            return np.nan if v is None or isinstance(v, str) else float(v)

        combos = list(itertools.product(*(a.values for a in group))) or [()]
        gnames = [a.name for a in group]
        title = f"{study.name}: {fig_name}"
        if fig_name == "critical_speed_kmh":
            title += f" (stable to {vmax:g} km/h drawn at {vmax:g})"
        if y is None:
            fig, ax = plt.subplots(figsize=(7, 4.5), layout="constrained")
            for combo in combos:
                sel = [r for r in rows if all(r.get(n) == v for n, v in zip(gnames, combo))]
                xs = list(x.values)
                data = [[val(r) for r in sel if r.get(x.name) == xv] for xv in xs]
                mean = np.array([np.nanmean(d) if d and not np.all(np.isnan(d)) else np.nan for d in data])
                lab = ", ".join(f"{n}={v}" for n, v in zip(gnames, combo)) or None
                line, = ax.plot(xs, mean, marker="o", ms=3, label=lab)
                if replicate:
                    lo = np.array([np.nanmin(d) if d and not np.all(np.isnan(d)) else np.nan for d in data])
                    hi = np.array([np.nanmax(d) if d and not np.all(np.isnan(d)) else np.nan for d in data])
                    ax.fill_between(xs, lo, hi, alpha=0.2, color=line.get_color())
            if _use_log(x):
                ax.set_xscale("log")
            ax.set_xlabel(_label(x.name))
            ax.set_ylabel(fig_name)
            if replicate:
                title += f"\nlines: mean over {replicate[0].name}; bands: min to max"
            ax.grid(True, which="both", alpha=0.4)
            if combos != [()]:
                ax.legend(fontsize=7)
            ax.set_title(title, fontsize=9)
        else:
            nr = len(group[0].values) if len(group) == 2 else 1
            nc = len(group[-1].values) if group else 1
            fig, axs = plt.subplots(nr, nc, figsize=(4.2 * nc + 1.2, 3.6 * nr + 0.6), squeeze=False,
                                    layout="constrained")
            grids = []
            xi = {v: i for i, v in enumerate(x.values)}
            yi = {v: i for i, v in enumerate(y.values)}
            for combo in combos:
                acc = [[[] for _ in x.values] for _ in y.values]
                for r in rows:
                    if all(r.get(n) == v for n, v in zip(gnames, combo)) and r.get(x.name) in xi \
                            and r.get(y.name) in yi:
                        acc[yi[r[y.name]]][xi[r[x.name]]].append(val(r))
                Z = np.array([[np.nanmean(c) if c and not np.all(np.isnan(c)) else np.nan for c in row]
                              for row in acc])
                grids.append(Z)
            finite = np.concatenate([g[np.isfinite(g)] for g in grids]) if grids else np.array([])
            levels = np.linspace(finite.min(), finite.max(), 13) if finite.size and finite.max() > finite.min() \
                else None
            cs = None
            for k, (combo, Z) in enumerate(zip(combos, grids)):
                ax = axs[k // nc][k % nc]
                X, Y = np.meshgrid(np.array(x.values, float), np.array(y.values, float))
                if levels is not None and np.isfinite(Z).sum() >= 4:
                    cs = ax.contourf(X, Y, np.ma.masked_invalid(Z), levels=levels, cmap="viridis")
                    ax.contour(X, Y, np.ma.masked_invalid(Z), levels=levels, colors="k", linewidths=0.3)
                if _use_log(x):
                    ax.set_xscale("log")
                if _use_log(y):
                    ax.set_yscale("log")
                ax.set_xlabel(_label(x.name), fontsize=8)
                ax.set_ylabel(_label(y.name), fontsize=8)
                if combo:
                    ax.set_title(", ".join(f"{n}={v:g}" if isinstance(v, float) else f"{n}={v}"
                                           for n, v in zip(gnames, combo)), fontsize=8)
            if cs is not None:
                fig.colorbar(cs, ax=axs.ravel().tolist(), label=fig_name)
            fig.suptitle(title, fontsize=9)
        p = Path(out_dir) / f"{fig_name}.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    return paths

