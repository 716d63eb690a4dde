"""The plot of a co-simulation study over the communication step: accuracy against speed (issue 9).

For a ``cosim`` study with a ``step_size`` axis (e.g. the built-in ``cosim-convergence``: step x algorithm x
input hold), one figure ``step_convergence.png`` with three panels against the step:

- the peak |wheelset lateral displacement| and the peak |attack angle| of each run as a relative error [%]
  against the reference run: the finest step with first-order hold and the same algorithm (the most accurate
  run of the study; with only zero-order runs, the finest zero-order one);
- the real-time factor of the stepping loop,

one line per algorithm and input hold, so the trade-off between step, accuracy and speed is seen.
"""
from __future__ import annotations

import math
from pathlib import Path

FIGURE = "step_convergence.png"
_PEAKS = (("max_abs_lateral_displacement_mm", "peak |lateral displacement|"),
          ("max_abs_attack_angle_mrad", "peak |attack angle|"))


def _number(v):
    return None if v is None or isinstance(v, str) or (isinstance(v, float) and math.isnan(v)) else float(v)


def step_errors(rows, axis_names=()) -> list:
    """Per run: its step, algorithm, input hold, the relative peak errors [%] against its reference and the
    real-time factor.

    Parameters
    ----------
    rows : list of dict
        Result rows of the study (axis values and figures; failed runs are skipped).
    axis_names : sequence of str
        The study's axes: a run's reference has the same values of the axes other than step_size,
        algorithm and input_hold (seed, speed, ...).

    Returns
    -------
    list of dict
        Keys ``step_size``, ``algorithm``, ``input_hold``, ``real_time_factor`` and, per peak figure,
        ``<figure>_error_percent`` (None for the reference itself and when a value is missing).
    """
    ok = [r for r in rows if not r.get("error") and _number(r.get("step_size")) is not None]
    out = []
    for r in ok:
        algorithm = r.get("algorithm", "jacobi")
        others = [k for k in axis_names if k not in ("step_size", "algorithm", "input_hold")]
        same = [q for q in ok if q.get("algorithm", "jacobi") == algorithm and all(q.get(k) == r.get(k)
                                                                                   for k in others)]
        foh = [q for q in same if q.get("input_hold", "first-order") == "first-order"] or same
        ref = min(foh, key=lambda q: float(q["step_size"]))
        entry = {"step_size": float(r["step_size"]), "algorithm": algorithm,
                 "input_hold": r.get("input_hold", "first-order"),
                 "real_time_factor": _number(r.get("real_time_factor"))}
        for fig, _ in _PEAKS:
            a, b = _number(r.get(fig)), _number(ref.get(fig))
            entry[f"{fig}_error_percent"] = (None if r is ref or a is None or not b else 100.0 * abs(a - b) / abs(b))
        out.append(entry)
    return out


def plot_step_convergence(study, rows, out_dir) -> list:
    """Write ``step_convergence.png`` (see the module docstring); returns [its path] (empty without data)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    data = step_errors(rows, [a.name for a in study.axes])
    if not data:
        return []
    groups = sorted({(d["algorithm"], d["input_hold"]) for d in data})
    fig, axs = plt.subplots(1, 3, figsize=(15, 4.6), layout="constrained")
    for algorithm, hold in groups:
        sel = sorted((d for d in data if (d["algorithm"], d["input_hold"]) == (algorithm, hold)),
                     key=lambda d: d["step_size"])
        steps = {d["step_size"] for d in sel}
        xs = sorted(steps)
        label = f"{algorithm}, {hold} hold"
        style = "-" if hold == "first-order" else "--"

        def mean_of(key, x):
            v = [d[key] for d in sel if d["step_size"] == x and d[key] is not None]
            return float(np.mean(v)) if v else np.nan

        for ax, (fig_name, title) in zip(axs[:2], _PEAKS):
            ax.plot(np.array(xs) * 1e3, [mean_of(f"{fig_name}_error_percent", x) for x in xs], style,
                    marker="o", ms=4, label=label)
        axs[2].plot(np.array(xs) * 1e3, [mean_of("real_time_factor", x) for x in xs], style, marker="o", ms=4,
                    label=label)
    for ax, (_, title) in zip(axs[:2], _PEAKS):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_ylabel(f"{title}: error against the finest step [%]")
        ax.axhline(0.25, color="k", lw=0.8, ls=":")
        ax.text(ax.get_xlim()[0], 0.25, " 0.25 %", va="bottom", fontsize=7)
    axs[2].set_xscale("log")
    axs[2].set_yscale("log")
    axs[2].set_ylabel("real-time factor of the stepping loop [-]")
    for ax in axs:
        ax.set_xlabel("communication step [ms]")
        ax.grid(True, which="both", alpha=0.4)
        ax.legend(fontsize=7)
    fig.suptitle(f"{study.name}: peak errors against the finest step (first-order hold, same algorithm) and "
                 "real-time factor", fontsize=10)
    path = Path(out_dir) / FIGURE
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return [path]
