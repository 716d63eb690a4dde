"""Run an SSP archive in Ecos (ecospy 0.7.2) and return time series.

Ecos facts this relies on (all observed with Ecos 0.7.2 / ecospy):

- the step size is only the ``EcosSimulation(step_size=...)`` argument and the
  start time only ``init(start_time=...)``; the SSD's DefaultExperiment and the
  OSP step-size annotation are parsed but ignored (G-E3);
- parameter sets are applied only when ``init(parameter_set=<name>)`` names
  them, and an unknown name is silently ignored (G-E2): :func:`bogie.cosim.ssp.write_ssp`
  writes one set, ``"initialValues"``;
- ``step_until``/``step_for`` end one step short (G-E4), so the run is
  ``n_steps`` calls of ``sim.step()`` (time advances by float accumulation
  ``t + h``, as the returned time column shows);
- the CSV writer prints 6 decimals (G-E5), so values are read with ``get_real``
  after ``init`` and after every step;
- Ecos ignores fmi2Discard (G-E6): a failing FMU must make its failure visible
  in its outputs (the track FMU outputs NaN);
- every run leaves ``ecos_ssp_<uuid>/`` in the temp folder (G-E9). Ecos takes
  the temp folder from ``TMPDIR``, so the simulation is created with ``TMPDIR``
  pointing at a private folder that is removed afterwards; nothing of other
  processes' runs in ``/tmp`` is touched;
- ``import ecospy`` needs ``libtbb.so.12`` (Debian package ``libtbb12``) and the
  wheel ships its ``ecos``/``proxyfmu`` executables without the execute bit
  (G-E11): :func:`ensure_ecos_runnable` fixes the latter and names the former.
"""
from __future__ import annotations

import ctypes
import importlib.util
import math
import os
import shutil
import stat
import tempfile
import threading
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np

from bogie.cosim.ssp import SSD_FILE, SSD_NS
from bogie_core.errors import DependencyError, ParameterError

__all__ = ["DependencyError", "ensure_ecos_runnable", "run_ssp_in_ecos", "LIBTBB", "APT_PACKAGE"]

LIBTBB = "libtbb.so.12"
APT_PACKAGE = "libtbb12"
_EXECUTABLES = ("ecos", "proxyfmu")
_TMPDIR_LOCK = threading.Lock()


def ensure_ecos_runnable() -> Path:
    """Make ecospy usable and return its ``binaries`` folder.

    Sets the execute bit on the bundled ``ecos`` and ``proxyfmu`` executables
    (the wheel ships them mode 644), checks that ``libtbb.so.12`` can be loaded
    and that ``import ecospy`` works.

    Raises
    ------
    DependencyError
        ecospy not installed (``pip install ecospy``), ``libtbb.so.12`` missing
        (``apt-get install -y libtbb12``), the binaries cannot be made
        executable, or the import fails for another reason (message included).
    """
    spec = importlib.util.find_spec("ecospy")
    if spec is None or not spec.origin:
        raise DependencyError("ecospy is not installed in this Python: pip install ecospy")
    bin_dir = Path(spec.origin).resolve().parent / "binaries"
    if not bin_dir.is_dir():
        raise DependencyError(f"ecospy has no binaries folder at {bin_dir}; reinstall ecospy")
    for name in _EXECUTABLES:
        exe = bin_dir / name
        if not exe.is_file():
            continue  # e.g. a platform without that tool; the library API does not need it
        mode = exe.stat().st_mode
        if mode & stat.S_IXUSR == 0:
            try:
                exe.chmod(mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH)
            except OSError as exc:
                raise DependencyError(f"cannot make {exe} executable ({exc}); run: chmod +x {exe}") from None
    try:
        ctypes.CDLL(LIBTBB)
    except OSError as exc:
        raise DependencyError(
            f"{LIBTBB} (Intel oneTBB, needed by ecospy's libecosc.so) cannot be loaded: {exc}. "
            f"Install it with: apt-get install -y {APT_PACKAGE}") from None
    try:
        import ecospy  # noqa: F401
    except Exception as exc:
        raise DependencyError(f"import ecospy failed: {exc!r}") from None
    return bin_dir


def _check_args(step_size, n_steps, outputs):
    problems = []
    if isinstance(step_size, bool) or not isinstance(step_size, (int, float)) or not (
            math.isfinite(step_size) and step_size > 0):
        problems.append(f"step_size must be a finite number > 0, got {step_size!r}")
    if isinstance(n_steps, bool) or not isinstance(n_steps, int) or n_steps < 0:
        problems.append(f"n_steps must be an integer >= 0, got {n_steps!r}")
    bad = [o for o in outputs if not isinstance(o, str) or o.count("::") != 1
           or not all(o.split("::"))]
    if bad:
        problems.append(f"outputs must be 'instance::variable' identifiers, got {bad}")
    if problems:
        raise ParameterError(problems)


def _default_start_time(ssp_path) -> float:
    """startTime of the SSD's DefaultExperiment (0 if absent or unreadable)."""
    try:
        with zipfile.ZipFile(ssp_path) as z:
            root = ET.fromstring(z.read(SSD_FILE))
        exp = root.find(f"{{{SSD_NS}}}DefaultExperiment")
        return float(exp.get("startTime", 0.0)) if exp is not None else 0.0
    except Exception:
        return 0.0


def run_ssp_in_ecos(ssp_path, step_size: float, n_steps: int, outputs: list, *, start_time=None,
                    parameter_set: str = "initialValues", log_level: str = "warn"):
    """Simulate an SSP archive in Ecos with fixed steps and return the Real outputs.

    Parameters
    ----------
    ssp_path : str or path-like
        The ``.ssp`` archive (e.g. from :func:`bogie.cosim.ssp.write_ssp`).
    step_size : float
        Communication step [s] (Ecos does not take it from the SSP).
    n_steps : int
        Number of steps.
    outputs : list of str
        Real variables as ``"instance::variable"``.
    start_time : float or None
        Start time [s]; None takes the SSD's DefaultExperiment startTime (default 0).
    parameter_set : str
        The ssv:ParameterSet name to apply at initialisation.
    log_level : str
        Ecos log level: trace, debug, info, warn, err or off.

    Returns
    -------
    numpy.ndarray, shape (n_steps + 1, 1 + len(outputs))
        Column 0 the time (row 0 right after initialisation), then the outputs.

    Raises
    ------
    DependencyError
        See :func:`ensure_ecos_runnable`.
    ParameterError
        Bad arguments (before Ecos is started).
    RuntimeError
        Ecos failed to load the SSP, to initialise, or to read a variable
        (Ecos' own message included).
    """
    outputs = list(outputs)
    _check_args(step_size, n_steps, outputs)
    ssp_path = Path(ssp_path).resolve()
    if not ssp_path.is_file():
        raise FileNotFoundError(f"SSP archive {ssp_path} not found")
    ensure_ecos_runnable()
    from ecospy import EcosLib, EcosSimulation  # optional (the test extra), checked by ensure_ecos_runnable

    t0 = _default_start_time(ssp_path) if start_time is None else float(start_time)
    EcosLib.set_log_level(log_level)
    private_tmp = tempfile.mkdtemp(prefix="ecos_runner_")
    sim = None
    try:
        with _TMPDIR_LOCK:  # Ecos unpacks the SSP and the FMUs into $TMPDIR when the simulation is created
            old = os.environ.get("TMPDIR")
            os.environ["TMPDIR"] = private_tmp
            try:
                sim = EcosSimulation(ssp_path=str(ssp_path), step_size=float(step_size))
            except Exception as exc:
                raise RuntimeError(f"Ecos could not load {ssp_path}: {exc}") from None
            finally:
                if old is None:
                    os.environ.pop("TMPDIR", None)
                else:
                    os.environ["TMPDIR"] = old
        if not sim.init(start_time=t0, parameter_set=parameter_set):
            raise RuntimeError(f"Ecos failed to initialise {ssp_path}: {EcosLib.get_last_error()}")
        rows = np.empty((n_steps + 1, 1 + len(outputs)))

        def sample(i, t):
            rows[i, 0] = t
            for j, ident in enumerate(outputs):
                try:
                    rows[i, 1 + j] = sim.get_real(ident)
                except Exception as exc:
                    raise RuntimeError(f"Ecos cannot read {ident!r}: {exc}") from None

        sample(0, sim.get_time())
        for i in range(1, n_steps + 1):
            sample(i, sim.step())
        sim.terminate()
        return rows
    finally:
        if sim is not None:
            sim.free()
        shutil.rmtree(private_tmp, ignore_errors=True)
