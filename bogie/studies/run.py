"""Running a study: :func:`run_study` (resumable, incremental CSV, progress bar, Parquet, plots)."""
from __future__ import annotations

import csv
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

from tqdm import tqdm

from bogie.cosim.build import DEFAULT_DEST
from bogie.studies.cases import expand_cases
from bogie.studies.executors import EXECUTORS, CaseExecutor, auto_chunk_size, ensure_fmus, execute, fmu_bundle
from bogie.studies.results import (
    RESULTS_CSV,
    RESULTS_PARQUET,
    claim_folder,
    format_value,
    open_table,
    read_results,
    write_csv,
    write_parquet,
)
from bogie.studies.schema import Study
from bogie_core.errors import StudyError


@dataclass
class SweepResult:
    """What :func:`run_study` did.

    Attributes
    ----------
    out_dir, csv_path : Path
    parquet_path : Path or None
        None when pyarrow is not installed.
    plot_paths : list of Path
    n_cases, n_computed, n_skipped, n_failed : int
        Cases in the study; computed by this run; skipped (already in the table); with an error.
    wall_time_s : float
        Wall-clock time of the run [s].
    """

    out_dir: Path
    csv_path: Path
    parquet_path: Path | None
    plot_paths: list = field(default_factory=list)
    n_cases: int = 0
    n_computed: int = 0
    n_skipped: int = 0
    n_failed: int = 0
    n_dropped: int = 0
    wall_time_s: float = 0.0


def run_study(study: Study, out_dir, executor: str = "local", dask_address: str | None = None, workers: int = 2,
              progress: bool = True, plots: bool = True, retry_failed: bool = False, restart: bool = False,
              fmu_dir=None, chunk_size: int | None = None, upload_code: bool = False) -> SweepResult:
    """Run every case of a study not yet in ``out_dir/results.csv``.

    Parameters
    ----------
    study : Study
    out_dir : path
        Output folder: ``results.csv`` (appended as cases finish, flushed each chunk; rewritten
        in case order at the end), ``results.parquet`` (when pyarrow is installed), ``study.json``
        and one PNG per plotted figure.
    executor : {"local", "dask", "serial"}
        ``local``: a process pool of ``workers`` processes; ``dask``: a Dask distributed
        cluster at ``dask_address`` (``"local"`` starts a LocalCluster of ``workers``
        single-threaded processes); ``serial``: this process.
    dask_address : str, optional
        Scheduler address such as ``tcp://host:8786``, or ``"local"``.
    workers : int
        Processes of the local pool / LocalCluster (default 2).
    progress : bool
        Show a tqdm progress bar with ETA (on stderr).
    plots : bool
        Write the line/contour plots.
    retry_failed : bool
        Also recompute the cases recorded with an error.
    restart : bool
        Discard the folder's previous results first (also needed when the folder holds
        another study's results: same axes are fine, other analysis/preset/set/options are not).
    fmu_dir : path, optional
        Where the FMUs are (co-simulation; default ``fmus/`` of the checkout; missing ones are built).
        The local pool reads them there; on Dask they are shipped as bytes, broadcast once to
        every worker and written into a folder of each worker process.
    chunk_size : int, optional
        Cases per task (default: 1 for co-simulation, else about 16 tasks per worker, <= 50 cases).
    upload_code : bool
        Dask only: also send this project's Python packages to the workers (Client.upload_file),
        for workers where the project is not installed.

    Returns
    -------
    SweepResult

    Raises
    ------
    StudyError
        Bad executor or workers, the folder holds another study's results, Dask missing or unreachable.
    """
    started = time.perf_counter()
    if executor not in EXECUTORS:
        raise StudyError(f"executor must be 'local', 'dask' or 'serial', got {executor!r}")
    if executor == "dask" and not dask_address:
        raise StudyError("executor 'dask' needs dask_address (a scheduler address or 'local')")
    if not (isinstance(workers, int) and workers >= 1):
        raise StudyError(f"workers must be an integer >= 1, got {workers!r}")
    if chunk_size is not None and not (isinstance(chunk_size, int) and chunk_size >= 1):
        raise StudyError(f"chunk_size must be an integer >= 1, got {chunk_size!r}")
    if upload_code and executor != "dask":
        raise StudyError("upload_code (--upload-code) applies to the Dask executor only: add --dask ADDRESS")
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise StudyError(f"output folder {out_dir} is a file: give a folder (new or of this study)")
    created = not out_dir.exists()
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise StudyError(f"cannot create the output folder {out_dir}: {exc.strerror or exc}") from None
    lock = claim_folder(out_dir)
    rows = {}
    try:
        return _run_claimed(study, out_dir, executor, dask_address, workers, progress, plots, retry_failed,
                            restart, fmu_dir, chunk_size, upload_code, started, rows)
    except BaseException:
        # a run that created its folder and recorded nothing (e.g. an unreachable Dask scheduler) leaves none
        if created and not rows:
            lock.close()
            shutil.rmtree(out_dir, ignore_errors=True)
        raise
    finally:
        lock.close()


def _run_claimed(study, out_dir, executor, dask_address, workers, progress, plots, retry_failed, restart, fmu_dir,
                 chunk_size, upload_code, started, rows) -> SweepResult:
    """:func:`run_study` in its claimed (locked) output folder; ``rows`` collects the table's rows as they come."""
    csv_path, pq_path = out_dir / RESULTS_CSV, out_dir / RESULTS_PARQUET
    header, kept = open_table(study, out_dir, restart, retry_failed)
    rows.update(kept)
    cases = expand_cases(study)
    todo = [c for c in cases if c["case_id"] not in rows]
    n_skipped = len(cases) - len(todo)
    spec = study.spec()
    bundle = None
    if study.analysis == "cosim" and todo:
        fmu_dir = Path(fmu_dir or DEFAULT_DEST).resolve()
        ensure_fmus(study, fmu_dir)
        if executor == "dask":
            bundle = fmu_bundle(study, fmu_dir)
        else:
            spec["fmu_dir"] = str(fmu_dir)
    n_computed = 0
    if todo:
        size = chunk_size or auto_chunk_size(study, len(todo), workers)
        chunks = [todo[i:i + size] for i in range(0, len(todo), size)]
        n_computed = _run_chunks(CaseExecutor(executor, workers, dask_address, upload_code), spec, bundle, chunks,
                                 csv_path, header, rows, len(cases), n_skipped, progress, study.name)
    # the final table: this study's cases in case order
    wanted = {c["case_id"] for c in cases}
    n_dropped = sum(1 for k in rows if k not in wanted)
    final = [rows[c["case_id"]] for c in cases if c["case_id"] in rows]
    write_csv(csv_path, header, final)
    parquet = pq_path if write_parquet(study, final, pq_path) else None
    plot_paths = []
    if plots:
        from bogie.studies.plots import plot_study  # matplotlib: loaded only when plots are written

        plot_paths = plot_study(study, read_results(csv_path, study), out_dir)
    n_failed = sum(1 for r in final if r[-1])
    return SweepResult(out_dir, csv_path, parquet, plot_paths, len(cases), n_computed, n_skipped, n_failed,
                       n_dropped, time.perf_counter() - started)


def _run_chunks(executor, spec, bundle, chunks, csv_path, header, rows, n_total, n_skipped, progress, desc) -> int:
    """Run the chunks, appending each finished chunk's rows to the CSV (flushed) and to ``rows``; returns cases done."""
    done = 0
    values_of = {c["case_id"]: c for ch in chunks for c in ch}
    bar = tqdm(total=n_total, initial=n_skipped, unit="case", desc=desc, disable=not progress, smoothing=0.05,
               dynamic_ncols=True)
    with open(csv_path, "a", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)

        def record(results):
            nonlocal done
            for res in results:
                row = dict.fromkeys(header, "")
                row["case_id"] = res["case_id"]
                row.update({k: format_value(v) for k, v in values_of[res["case_id"]]["values"].items()})
                row.update({k: format_value(v) for k, v in res.items() if k in row and k != "case_id"})
                rows[res["case_id"]] = [row[h] for h in header]
                writer.writerow(rows[res["case_id"]])
            fh.flush()
            done += len(results)
            bar.update(len(results))

        try:
            execute(executor, spec, chunks, record, bundle)
        finally:
            bar.close()
    return done
