"""The ``bogie sweep`` command: parameter studies from a study file (see :mod:`bogie.studies`)."""
from __future__ import annotations

import argparse
import sys

from bogie.studies import builtin_studies, load_study, resolve_study, run_study
from bogie_core.errors import StudyError

EXIT_BAD_STUDY = 2
EXIT_CASES_FAILED = 1  # the study ran, and some of its cases failed (recorded with their error)
EXIT_INTERRUPTED = 130

STUDY_FORMAT = """\
study file format (TOML, or the same structure in JSON):

  name        = "my-map"                 # optional; default: the file name
  description = "..."                    # optional
  analysis    = "critical-speed"         # critical-speed | ride | curving | cosim
  preset      = "model-1-set-2"          # base preset (`bogie presets`); may instead be an axis
  joint_b     = "free"                   # free | locked (conventional form); not for cosim; may be an axis
  plots       = ["critical_speed_kmh"]   # optional: figures to plot (default per analysis)
  case_timeout_s = 300                   # optional: a case running longer is recorded as a timeout
                                         #   error (default 300 s; 3600 s for cosim)

  [set]                                  # fixed values applied to every case
  conicity = 0.2
  k_py     = 40e6

  [axes]                                 # the swept quantities, in order (the last varies fastest)
  ke1 = { start = 1e6, stop = 1e9, num = 50, log = true }   # num points, log-spaced
  ke2 = { start = 1e6, stop = 1e9, num = 50, log = true }
  k_sy = { start = 0.1e6, stop = 0.5e6, step = 0.1e6 }        # inclusive stepped range
  preset = ["model-1-set-2", "model-2-set-2"]                  # or an explicit list

  [options]                              # analysis options (defaults shown)
  vmax_kmh = 540                         # critical-speed: scan limit [km/h]
  scan_step_kmh = 10                     #   bracketing step [km/h]
  tolerance_kmh = 0.1                    #   bisection tolerance [km/h]
  classify = false                       #   add instability / mode columns

names for [set] and [axes]:
  every vehicle parameter (`bogie presets --show PRESET`, SI units), the derived ke1, ke2, ke3,
  alpha, plus ke (= ke1 = ke2) and k_ppsi_locked (b^2 k_w of the locked form [N*m/rad]; with alpha
  the secondary yaw stiffness is k_ppsi_locked/alpha, Eq. 7-2b/7-3b), preset and joint_b, the axis
  locked_form = ["levers", "thesis"] (with joint_b = locked: the explicit levers, or the thesis's
  reading with one k_spsi a bogie, Sec. 7.2), contact = ["linear", "nonlinear"] (critical-speed and
  curving only: the nonlinear contact of issue 12, docs/nonlinear-contact.md), and the analysis inputs:
    critical-speed  conicity (default 0.2)
    ride            speed_kmh (200), conicity (0.1)      options: track, f_min, f_max, n_freq
    curving         radius [m] (200), conicity (0.3), cant_deficiency [rad] (0)
                                                         options: necessary_conicity
    cosim           speed_kmh (80), conicity (0.2), controller (curve-detection | always-locked |
                    always-free | curvature-preview | path/to/Controller.fmu), seed (1)
                    options: stop_time, start_distance, step_size, route, irregularities,
                    algorithm, output_interval

A study with an unknown name, an empty axis, a bad range (missing start/stop, num < 1, a log range
through 0, step the wrong way) or out-of-range values is refused before anything runs, with every
problem listed (exit status 2), as are values outside the plausibility limits of the small-angle
linear model (bogie/analysis/limits.py: e.g. conicity <= 1, |radius| >= 50 m). Exit status 1 when
some cases failed, 130 after Ctrl-C (finished cases kept: rerun to resume).

output (--out, default sweeps/NAME): results.csv (a row per case: case_id, the axis values, the
figures and error; appended as cases finish, so an interrupted run resumes where it stopped: cases
already in the table are skipped), results.parquet (when pyarrow is installed), study.json and one
PNG per plotted figure (a line plot for one numeric axis, contour maps for two; further axes become
lines or panels, a seed axis is averaged). A failing case is recorded with its error; the others go
on.

executors: a local pool of --workers processes (default 2); --dask ADDRESS runs the same cases on a
Dask distributed cluster (--dask local starts a LocalCluster of --workers processes). For cosim the
FMU files are sent to the Dask workers as bytes (broadcast once) and written into each worker
process's own folder; the workers need this project installed, or use --upload-code.

built-in studies (bogie sweep --list): the thesis's maps fig4-8, fig4-10, fig4-11, fig4-14, fig4-15,
fig4-16, fig7-9, fig7-11 and cosim-default. More: docs/sweeps.md.
"""


def add_commands(sub):
    """Add ``sweep`` to the ``bogie`` sub-commands (an argparse subparsers object)."""
    p = sub.add_parser(
        "sweep", help="parameter study from a study file: a table, plots; local pool or Dask",
        description="Run a parameter study: every case of STUDY (a .toml/.json file or a built-in study "
                    "name) with one analysis, on a local process pool or a Dask cluster, into one tidy "
                    "table and plots. Resumable: cases already in the output table are skipped.",
        epilog=STUDY_FORMAT, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("study", nargs="?", metavar="STUDY", help="study file (.toml or .json) or built-in study name")
    p.add_argument("--list", action="store_true", help="list the built-in studies and exit")
    p.add_argument("--check", action="store_true", help="validate STUDY, print its axes and case count, run nothing")
    p.add_argument("--out", metavar="DIR", help="output folder (default sweeps/NAME)")
    p.add_argument("--workers", type=int, default=2, metavar="N",
                   help="worker processes of the local pool or of --dask local (default 2)")
    p.add_argument("--dask", metavar="ADDRESS",
                   help="run on a Dask distributed cluster: a scheduler address (tcp://host:8786) or 'local' "
                        "for a LocalCluster")
    p.add_argument("--upload-code", action="store_true",
                   help="with --dask: send this project's Python packages to the workers (Client.upload_file)")
    p.add_argument("--serial", action="store_true", help="run in this process (debugging)")
    p.add_argument("--num", type=int, metavar="N", help="re-grid every start/stop range axis to N points (quick look)")
    p.add_argument("--chunk-size", type=int, metavar="N", help="cases per task (default: automatic)")
    p.add_argument("--retry-failed", action="store_true", help="also recompute the cases recorded with an error")
    p.add_argument("--restart", action="store_true", help="discard the output folder's previous results first")
    p.add_argument("--fmu-dir", metavar="DIR", help="where the FMUs are for cosim studies (default fmus/; built "
                                                    "if missing)")
    p.add_argument("--no-plots", action="store_true", help="do not write the PNG plots")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_sweep)


def _list():
    for name, path in builtin_studies().items():
        s = load_study(path)
        print(f"{name:15s} {s.analysis:15s} {s.n_cases:6d} cases  {s.description}")


def cmd_sweep(args):
    if args.list:
        _list()
        return
    if not args.study:
        raise StudyError("give a STUDY file or built-in name (bogie sweep --list shows the built-in ones)")
    try:
        study = resolve_study(args.study)
    except StudyError as exc:
        # one line per problem (file: problem), exit status 2, nothing run
        where = f"{exc.source}: " if exc.source else ""
        for problem in exc.problems:
            print(f"bogie sweep: error: {where}{problem}", file=sys.stderr)
        raise SystemExit(EXIT_BAD_STUDY) from None
    if args.num is not None:
        study = study.with_num(args.num)
    if args.check:
        print(f"study {study.name}: analysis {study.analysis}, preset {study.preset}"
              + (f", joint B {study.joint_b}" if study.joint_b else "") + f", {study.n_cases} cases")
        for k, v in study.fixed:
            print(f"  set  {k} = {v}")
        for a in study.axes:
            vals = a.values if len(a.values) <= 6 else (*a.values[:3], "...", *a.values[-2:])
            print(f"  axis {a.name}: {len(a.values)} values ({a.spacing}): {', '.join(map(str, vals))}")
        return
    if args.dask and args.serial:
        raise StudyError("--dask and --serial exclude each other")
    if args.upload_code and not args.dask:
        raise StudyError("--upload-code applies to --dask only (it sends the code to Dask workers): add --dask ADDRESS")
    executor = "dask" if args.dask else ("serial" if args.serial else "local")
    out = args.out or f"sweeps/{study.name}"
    try:
        res = run_study(study, out, executor=executor, dask_address=args.dask, workers=args.workers,
                        progress=not args.no_progress, plots=not args.no_plots, retry_failed=args.retry_failed,
                        restart=args.restart, fmu_dir=args.fmu_dir, chunk_size=args.chunk_size,
                        upload_code=args.upload_code)
    except KeyboardInterrupt:
        print(f"bogie sweep: interrupted; the cases finished so far are kept in {out}/results.csv: run the same "
              "command again to resume", file=sys.stderr)
        return EXIT_INTERRUPTED
    print(f"study {study.name}: {res.n_cases} cases, {res.n_computed} computed, {res.n_skipped} already in the "
          f"table, {res.n_failed} failed ({res.wall_time_s:.1f} s)")
    if res.n_dropped:
        print(f"  {res.n_dropped} rows of cases no longer in the study were left out of the table")
    print(f"  table: {res.csv_path}" + (f", {res.parquet_path}" if res.parquet_path else
                                         " (install pyarrow for results.parquet)"))
    if res.plot_paths:
        print("  plots: " + ", ".join(str(p) for p in res.plot_paths))
    if res.n_failed:
        print(f"bogie sweep: {res.n_failed} of {res.n_cases} case(s) failed: see the error column of {res.csv_path}",
              file=sys.stderr)
        return EXIT_CASES_FAILED
    return 0


__all__ = ["add_commands", "cmd_sweep", "STUDY_FORMAT", "StudyError"]
