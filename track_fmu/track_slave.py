"""The track FMU: ``BogieTrack`` (pythonfmu 0.7.0 co-simulation slave).

The track is a pure function of time: the carbody centre runs at a constant
speed, ``s(t) = start_distance + speed * t`` (computed from t at every
communication point, never accumulated), and every output of the
:data:`bogie_core.contracts.TRACK` contract is evaluated at the bodies' own track
positions relative to the carbody:

====================  ==========================================
body                  longitudinal offset x from the carbody [m]
====================  ==========================================
w1 / w2 (leading)     +l0 + a / +l0 - a
w3 / w4 (trailing)    -l0 + a / -l0 - a
TL / TR (bogies)      +l0 / -l0
====================  ==========================================

Geometry (Li, thesis, §2.1): the local-frame offsets are the small-angle
(linear-model) ones of :func:`track_fmu.geometry.linearised_frame_offsets`,

- ``frame_yaw = theta(s + x) - theta(s)``  (x/R on a curve),
- ``frame_lateral = int_s^{s+x} (theta(u) - theta(s)) du``  (x^2/(2R) on a curve),

and their rates at ds/dt = v are the exact time derivatives of those forms
(Leibniz rule, theta' = kappa):

- ``frame_yaw_rate = v (kappa(s + x) - kappa(s))``,
- ``frame_lateral_rate = v (theta(s + x) - theta(s) - x kappa(s)) = v (frame_yaw - x kappa(s))``.

The irregularities are sampled at each wheelset's own distance ``s + x_w``, so
wheelset 4 sees what wheelset 1 saw ``2 (l0 + a) / v`` earlier.  They are
tabulated (``IrregularityField.with_grid``) in fixed chunks of
:data:`CHUNK_LENGTH` metres on one global 0.05 m grid, so a value depends on
the distance alone: whether the chunks were built eagerly at initialisation
(stop time known from ``fmi2SetupExperiment``) or lazily when first reached
(stop time not given) makes no difference to the results.

Error handling (pythonfmu 0.7.0): an exception escaping a callback is
fmi2Fatal and leaves the host unstable, and ``exit_initialization_mode``'s
return value is ignored by the C++ wrapper (it always reports fmi2OK unless
Python raises). So bad parameters never raise: initialisation logs one error
naming every culprit, sets every output to NaN (visible to masters such as
Ecos that ignore fmi2Discard) and every later ``do_step`` returns False
(fmi2Discard) with the reason logged.
"""
from __future__ import annotations

import math

import numpy as np
from pythonfmu import Fmi2Slave

from bogie_core.contracts import TRACK
from bogie_core.slave_kit import (
    ContractValues,
    guard_library_exit,
    install_vectorised_access,
    keep_script_namespace_alive,
    log_error,
    log_info,
    register_contract,
)

keep_script_namespace_alive(globals())  # pythonfmu 0.7.0 re-executes this script on every instantiation
from bogie_core.errors import ParameterError
from track_fmu.track_model import _OUTPUTS, _PARAMETERS, TrackModel  # noqa: F401


class BogieTrack(Fmi2Slave):
    """Track FMU: geometry, local frames and irregularities along a route at constant speed."""

    author = "perfect-steering-bogie"
    description = ("Track of the perfect-steering bogie vehicle (Li, thesis): curvature, cant, local track "
                   "frames of the wheelsets and bogies relative to the carbody and track irregularities, "
                   "as functions of time at constant speed")

    def __init__(self, **kwargs):
        # cheap: runs at build time and on every fmi2Instantiate / fmi2Reset
        super().__init__(**kwargs)
        guard_library_exit(self)  # pythonfmu 0.7.0 exit crash (slave_support)
        self._store = ContractValues(TRACK)
        register_contract(self, TRACK, self._store)
        install_vectorised_access(self, self._store)
        self._model = None
        self._error = None
        self._start_time = 0.0
        self._stop_time = None
        self._time = 0.0
        self._step = None  # the last step size (the slopes are taken over it), None before the first step

    # --------------------------------------------------------------------- FMI callbacks
    def setup_experiment(self, start_time, stop_time, tolerance):
        self._start_time = float(start_time)
        self._stop_time = None if stop_time is None else float(stop_time)
        self._time = self._start_time

    def exit_initialization_mode(self):
        # the return value is ignored by pythonfmu 0.7.0 (always fmi2OK unless Python raises, which
        # is fmi2Fatal): report failures through the log, NaN outputs and a refused do_step instead
        try:
            self._initialise(self._parameter_values(), self._start_time, self._stop_time)
        except Exception as exc:  # never let an exception escape (fmi2Fatal)
            self._fail(f"initialisation failed: {exc!r}")

    def do_step(self, current_time, step_size):
        if self._model is None:
            log_error(self, f"{self.instance_name}: do_step at t={current_time!r} refused: "
                            f"{self._error or 'not initialised'}")
            return False
        try:
            self._publish_step(current_time, step_size)
            return True
        except Exception as exc:
            log_error(self, f"{self.instance_name}: do_step at t={current_time!r} failed: {exc!r}")
            return False

    # ------------------------------------------------------------------------ state hooks
    def _get_fmu_state(self):
        return {"time": float(self._time), "step": self._step, "start_time": float(self._start_time),
                "stop_time": self._stop_time, "parameters": self._parameter_values(),
                "initialised": self._model is not None, "error": self._error}

    def _set_fmu_state(self, state):
        try:
            params = dict(state["parameters"])
            start, stop = float(state["start_time"]), state["stop_time"]
            self._start_time, self._stop_time = start, (None if stop is None else float(stop))
            for name in _PARAMETERS:
                if name in params:
                    self._store.values[name] = params[name]
            if not state["initialised"]:   # a state saved after a failed initialisation
                self._model, self._error = None, state["error"]
                self._time = float(state["time"])
                for name in _OUTPUTS:
                    self._store.values[name] = math.nan
                return
            if self._model is None or self._model.params != self._parameter_values():
                self._initialise(self._parameter_values(), start, self._stop_time)
            if self._model is not None:
                self._step = state.get("step")
                self._publish(float(state["time"]), self._step)
        except Exception as exc:
            self._fail(f"restoring the FMU state failed: {exc!r}")

    # ---------------------------------------------------------------------------- helpers
    def _parameter_values(self) -> dict:
        return {name: self._store.values[name] for name in _PARAMETERS}

    def _initialise(self, params, start_time, stop_time):
        if self._store.rejected:
            self._fail("bad parameters: " + "; ".join(self._store.rejected))
            return
        try:
            model = TrackModel(params, start_time, stop_time)
        except ParameterError as exc:
            self._fail("bad parameters: " + "; ".join(exc.problems))
            return
        self._model, self._error = model, None
        self._publish(start_time)
        log_info(self, f"{self.instance_name}: {model.describe()}")

    _BATCH = 2000  # steps tabulated at once on the communication grid

    def _publish(self, t, step=None):
        """Outputs at t, with the slopes over ``step`` (default the communication_step parameter)."""
        self._store.values.update(self._model.outputs(t, step))
        self._time = t

    def _publish_step(self, current_time, step_size):
        """Outputs at the end of the step, on the grid t = start + k*h (never current_time + h summed).

        The outputs are computed in batches of _BATCH steps of the same size; a value depends only on its
        grid time, so a restored state reproduces the run bit for bit.
        """
        cache = getattr(self, "_cache", None)
        # hosts pass h = t_next - t, which differs from the nominal step in the last bits: the batch is
        # reused for a step within 1e-9 relative of the one it was built for (and on its grid)
        if cache is not None and abs(step_size - cache["h"]) <= 1e-9 * cache["h"]:
            step_size = cache["h"]
        k = round((current_time - self._start_time) / step_size) + 1
        if cache is None or cache["h"] != step_size or not (cache["k0"] <= k < cache["k0"] + cache["n"]):
            n = self._BATCH
            if self._stop_time is not None:  # no further than the stop time (the tables end there)
                k_stop = math.ceil((self._stop_time - self._start_time) / step_size - 1e-9)
                n = max(1, min(n, k_stop - k + 1))
            batch = self._model.outputs_on_grid(self._start_time, step_size, k, n)
            cache = self._cache = {"h": step_size, "k0": k, "n": n, "names": list(batch),
                                   "rows": np.column_stack(list(batch.values()))}
        self._store.values.update(zip(cache["names"], cache["rows"][k - cache["k0"]].tolist()))
        self._time = self._start_time + k * step_size
        self._step = step_size

    def _fail(self, message):
        self._model = None
        self._error = message
        for name in _OUTPUTS:
            self._store.values[name] = math.nan
        log_error(self, f"{self.instance_name}: {message}")
