"""Where the cases run: one executor path through :mod:`concurrent.futures`.

Every executor is a :class:`concurrent.futures.Executor`, and :func:`execute` is the one loop that
submits chunks of cases to it, waits for the first finished ones and records them:

- ``local``: a :class:`~concurrent.futures.ProcessPoolExecutor` of spawned processes (no inherited
  threads or FMU instances). At most ``workers + 1`` chunks are in flight, so a worker process that
  crashes (which breaks the whole pool) takes down only those; they are then re-run one case at a
  time in a fresh pool (quarantine), so only the case that crashed its worker is lost.
- ``dask``: a Dask distributed cluster through ``Client.get_executor()`` (an address, or ``local``
  for a LocalCluster); everything is submitted at once and the scheduler balances the load and
  reschedules the tasks of a worker that dies. The FMU files of a co-simulation study are
  scattered to every worker once (broadcast) and each task names them.
- ``serial``: this process, one chunk at a time (debugging, profiling).
"""
from __future__ import annotations

import hashlib
import importlib
import logging
import multiprocessing
import os
import signal
import sys
import tempfile
import zipfile
from collections import deque
from concurrent.futures import FIRST_COMPLETED, Executor, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

from bogie.cosim.build import ROOT, build_fmus
from bogie.cosim.scenarios import CONTROLLER_FMUS
from bogie.studies import runners
from bogie.studies.schema import ANALYSES
from bogie_core.errors import StudyError

EXECUTORS = ("local", "dask", "serial")


def process_pool(workers: int, spawn: bool = True) -> ProcessPoolExecutor:
    """A process pool of ``workers`` processes: the local executor of the sweep and of ``bogie stability --map``.

    ``spawn`` (the sweep): fresh interpreters that inherit no threads and no FMU instances; otherwise the
    platform's default start method (fork on Linux), which saves each worker the interpreter's start-up
    where the parent holds no FMU (the analyses' maps).
    """
    context = multiprocessing.get_context("spawn") if spawn else None
    return ProcessPoolExecutor(max_workers=workers, mp_context=context, initializer=_ignore_sigint)


def _ignore_sigint():
    """Worker initialiser: Ctrl-C reaches the whole process group; the parent alone handles it (and ends the workers)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def terminate_pool(pool: ProcessPoolExecutor) -> None:
    """End a process pool now (after Ctrl-C or an error): its worker processes are terminated, queued work cancelled."""
    for proc in list((getattr(pool, "_processes", None) or {}).values()):
        if proc.is_alive():
            proc.terminate()
    pool.shutdown(wait=False, cancel_futures=True)


class InProcessExecutor(Executor):
    """An Executor that runs each call at once in this process and returns a finished Future."""

    def submit(self, fn, /, *args, **kwargs):
        fut = Future()
        try:
            fut.set_result(fn(*args, **kwargs))
        except Exception as exc:
            fut.set_exception(exc)
        return fut


class CaseExecutor:
    """An executor of :mod:`concurrent.futures` with what :func:`execute` needs to know about it.

    Parameters
    ----------
    kind : {"local", "dask", "serial"}
    workers : int
        Processes of the local pool or of a Dask LocalCluster.
    dask_address : str, optional
        Scheduler address (``tcp://host:8786``) or ``"local"``.
    upload_code : bool
        Dask: send this project's packages to the workers first (``Client.upload_file``).

    Attributes
    ----------
    max_in_flight : int
        Chunks submitted and not yet finished, at most.
    """

    def __init__(self, kind, workers=2, dask_address=None, upload_code=False):
        self.kind, self.workers, self.dask_address, self.upload_code = kind, workers, dask_address, upload_code
        self.max_in_flight = {"local": workers + 1, "serial": 1}.get(kind, 10 ** 9)
        self.executor = self.client = self.cluster = None
        self.bundle = None

    def open(self, bundle=None):
        """Start the executor; ``bundle`` (Dask: the FMU files) is sent to every worker once."""
        if self.kind == "local":
            self.executor = process_pool(self.workers)
        elif self.kind == "serial":
            self.executor, self.bundle = InProcessExecutor(), bundle
        else:
            self._open_dask(bundle)

    def _open_dask(self, bundle):
        try:  # optional (the dask extra), so imported only when a study asks for Dask
            import dask
            from distributed import Client, LocalCluster
        except ImportError:
            raise StudyError("--dask needs dask.distributed: pip install 'perfect-steering-bogie[dask]' "
                             "(or pip install 'dask[distributed]')") from None
        if self.dask_address == "local":
            # the statistical profiler samples every worker thread each 10 ms: on a small machine that is
            # CPU the cases need; the nannies hand this configuration to their worker processes
            with dask.config.set({"distributed.worker.profile.enabled": False}):
                self.cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1, processes=True,
                                            dashboard_address=None, silence_logs=logging.WARNING)
            self.client = Client(self.cluster)
        else:
            try:
                self.client = Client(self.dask_address, timeout=30)
            except (OSError, ValueError, TypeError) as exc:  # unreachable, timed out, or not an address (foo://)
                raise StudyError(f"cannot reach the Dask scheduler at {self.dask_address!r}: {exc}") from None
        if self.upload_code:
            self.client.upload_file(str(code_archive()))
        self.executor = self.client.get_executor(pure=False)
        try:  # the workers must be able to import this project (and so unpickle run_cases)
            self.executor.submit(_probe).result(timeout=120)
        except Exception as exc:
            self.close()
            raise StudyError(f"the Dask workers at {self.dask_address!r} cannot run the cases "
                             f"({runners.one_line(exc)}): install this project on them or pass --upload-code") from None
        self.bundle = self.client.scatter([bundle], broadcast=True)[0] if bundle is not None else None

    def submit(self, spec, chunk) -> Future:
        """Run :func:`bogie.studies.runners.run_cases` on a chunk of cases."""
        return self.executor.submit(runners.run_cases, spec, chunk, self.bundle)

    def crashed(self, exc) -> bool:
        """True when ``exc`` says a worker process died and took the local pool down with it."""
        return self.kind == "local" and isinstance(exc, BrokenProcessPool)

    def restart(self):
        """A fresh local pool after a crash."""
        self.executor.shutdown(wait=True)
        self.executor = process_pool(self.workers)

    def close(self, cancel=False):
        if self.executor is not None and self.client is None:
            if cancel and isinstance(self.executor, ProcessPoolExecutor):
                terminate_pool(self.executor)  # do not wait for running cases (Ctrl-C must not hang)
            else:
                self.executor.shutdown(wait=True, cancel_futures=cancel)
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()
        self.executor = self.client = self.cluster = None


def execute(executor: CaseExecutor, spec: dict, chunks: list, record, bundle=None) -> None:
    """Run the chunks of cases on ``executor``, calling ``record(results)`` with each finished chunk.

    A task that fails (it could not run) is split into single cases; a single case that fails is
    recorded with the error. After a crash of the local pool the suspects (every chunk in flight)
    are re-run one case at a time in a fresh pool, so a case that takes its worker down is recorded
    with that error and the others are computed.
    """

    def failed(ch, exc, alone):
        return [{"case_id": c["case_id"], "error": ("worker process died while running this case alone: "
                                                    if alone else "task failed: ") + runners.one_line(exc)}
                for c in ch]

    queue, quarantine, in_flight = deque(chunks), deque(), {}
    try:
        executor.open(bundle)
        while queue or quarantine or in_flight:
            if quarantine:
                if not in_flight:
                    ch = quarantine.popleft()
                    in_flight[executor.submit(spec, ch)] = (ch, True)
            else:
                while queue and len(in_flight) < executor.max_in_flight:
                    ch = queue.popleft()
                    in_flight[executor.submit(spec, ch)] = (ch, False)
            crashed = False
            finished, _ = wait(in_flight, return_when=FIRST_COMPLETED)
            while finished:
                for fut in finished:
                    ch, alone = in_flight.pop(fut)
                    try:
                        results = fut.result()
                    except Exception as exc:
                        if executor.crashed(exc):
                            crashed = True
                            if alone:
                                record(failed(ch, exc, True))
                            else:
                                quarantine.extend([c] for c in ch)
                        elif len(ch) > 1:
                            queue.extendleft([c] for c in reversed(ch))
                        else:
                            record(failed(ch, exc, False))
                        continue
                    record(results)
                # a broken pool fails every task still in it: collect them all before restarting
                finished = wait(in_flight, return_when=FIRST_COMPLETED)[0] if crashed and in_flight else None
            if crashed:
                executor.restart()
    except BaseException:
        executor.close(cancel=True)
        raise
    executor.close()


def auto_chunk_size(study, n_todo: int, workers: int) -> int:
    """Cases per task: 1 for costly cases (co-simulation), else about 16 tasks per worker, <= 50 cases."""
    if ANALYSES[study.analysis].per_case_cost == "large":
        return 1
    return max(1, min(50, -(-n_todo // (max(workers, 1) * 16))))


# ------------------------------------------------------------------------- co-simulation: FMUs and code

def _controllers(study) -> set:
    ctrls = {v for a in study.axes if a.name == "controller" for v in a.values}
    return ctrls | {dict(study.fixed).get("controller", ANALYSES["cosim"].inputs["controller"])}


def ensure_fmus(study, fmu_dir) -> None:
    """Build the FMUs a co-simulation study needs into ``fmu_dir`` when they are missing."""
    fmu_dir = Path(fmu_dir)
    need = ["BogieVehicle", "BogieTrack"] + [CONTROLLER_FMUS[c][:-4] for c in _controllers(study)
                                             if c in CONTROLLER_FMUS]
    missing = [n for n in need if not (fmu_dir / f"{n}.fmu").is_file()]
    if missing:
        print(f"building {', '.join(missing)} into {fmu_dir} ...", file=sys.stderr)
        build_fmus(fmu_dir, missing)


def fmu_bundle(study, fmu_dir) -> dict:
    """The FMU files a co-simulation study needs, as bytes (for workers without the client's filesystem)."""
    fmu_dir = Path(fmu_dir)
    names = ["BogieVehicle.fmu", "BogieTrack.fmu"] + sorted(CONTROLLER_FMUS[c] for c in _controllers(study)
                                                             if c in CONTROLLER_FMUS)
    files = {n: (fmu_dir / n).read_bytes() for n in names}
    custom = {}
    for value, path in dict(study.controller_paths).items():
        data = Path(path).read_bytes()
        name = f"custom_{hashlib.sha256(data).hexdigest()[:10]}_{Path(path).name}"
        files[name] = data
        custom[value] = name
    h = hashlib.sha256()
    for n in sorted(files):
        h.update(n.encode())
        h.update(hashlib.sha256(files[n]).digest())
    return {"digest": h.hexdigest(), "files": files, "controllers": custom}


def code_archive() -> Path:
    """A zip of this project's Python packages, for Client.upload_file (workers without the project)."""
    path = Path(tempfile.mkdtemp(prefix="bogie_code_")) / "bogie_project.zip"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for pkg in ("vehicle_fmu", "track_fmu", "controller_fmu", "bogie_core", "bogie"):
            for f in sorted((ROOT / pkg).rglob("*")):
                if f.is_file() and "__pycache__" not in f.parts and f.suffix in (".py", ".toml", ".json"):
                    zf.write(f, f.relative_to(ROOT).as_posix())
    return path


def _probe():
    """Run on a Dask worker before the cases: imports the code the cases run."""
    importlib.import_module("bogie.studies.runners")
    return os.getpid()
