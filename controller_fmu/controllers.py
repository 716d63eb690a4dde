"""Reconfigurable-mechanism controllers as pure step functions (Li, thesis, Sec. 7.1).

The reconfigurable mechanism switches each bogie of a perfect-steering vehicle
between two configurations by connecting or disconnecting joint B of its
steering levers (thesis Fig. 7.1, Sec. 7.1.2):

* **conventional** -- joint B connected (locked): the steering linkages act as
  primary/secondary yaw stiffnesses (Sec. 7.2); good stability, poor curving;
* **perfect steering** -- joint B disconnected (free): the levers turn about
  joint A; perfect curving, at the price of low-conicity instability.

The vehicle should be perfect steering on (sharp) curves and conventional
elsewhere. Connecting joint B again takes two steps (Sec. 7.1.2): restore the
lever to neutral (psi_L = 0), then hold it. Here the controller does the first
step -- it commands ``jointB_command = 1`` and applies a restoring force at
joint B -- and the vehicle does the second: it locks joint B itself once the
lever is within its lock tolerance (the cored pin of Fig. 7.6 dropping in) and
reports ``jointB_state = 2``.

Every controller is a step function with explicit state::

    new_state, outputs = step(params, state, inputs, t, h)

``inputs`` and ``outputs`` are dicts keyed by the variable names of the
controller contract (:data:`bogie_core.contracts.CONTROLLER`); ``params`` and
``state`` are small frozen dataclasses; ``t`` is the communication point at
the start of the step [s] and ``h`` the step size [s]; the outputs are the
values at ``t + h``. The inputs are the values at ``t`` (what a co-simulation
master sets before ``fmi2DoStep``). Nothing here imports pythonfmu: the thin
slaves in this package wrap these functions, and the same functions are used
directly in tests and in-process simulations.

Controllers (``CONTROLLERS`` maps model names to their :class:`Controller`):

``curve_detection``
    Sensor-based (Sec. 7.1.3): the bogie yaw relative to the carbody is about
    l0 / R on a curve and about 0 on straight track; each bogie unlocks when its
    own |relative yaw| has stayed above ``unlock_yaw`` for ``dwell_time`` and
    relocks when it has stayed below ``relock_yaw`` for ``dwell_time``.
``always_locked``
    Conventional vehicle: always command 1 (restore, then lock).
``always_free``
    Perfect-steering vehicle: always command 0, no force.
``curvature_preview``
    Map/preview based: hysteresis on |curvature_preview| from the track with a
    dwell distance; the trailing bogie repeats the leading bogie's decisions
    ``bogie_spacing / speed`` later.

Per-slot commands: the lever slots L1, L2 belong to the leading bogie (TL) and
L3, L4 to the trailing bogie (TR). Model I uses all four, Model II only L1 and
L3; a controller simply commands every slot from its bogie's decision (the
vehicle ignores the unused slots).

Mode of a bogie (``mode_TL``, ``mode_TR``):

* ``MODE_PERFECT_STEERING`` (1) when the controller's decision is "free";
* when the decision is "lock": ``MODE_CONVENTIONAL`` (0) once the bogie's
  joints report locked, ``MODE_RESTORING`` (2) until then. A bogie counts as
  locked when at least one of its slots reports ``JOINT_B_LOCKED`` and none
  reports ``JOINT_B_RESTORING``. (A Model II vehicle reports its unused slot as
  0 = free and never restores it; right after a command change the vehicle
  still reports the previous states for one communication step, when no slot is
  locked yet -- so both cases come out right.)

Restoring force, per slot, while the command is 1 and the slot is not yet
locked (the force at joint B, at distance ``d`` from joint A, positive turning
the lever positive, so it opposes the lever angle)::

    F = clip(-restoring_gain * d * lever_angle, -actuator_capacity, +actuator_capacity)

It is 0 when the slot reports locked (the pin holds the lever) and when the
command is 0. The defaults -- 30 kN capacity, 4 MN/m gain, d = 0.5 m -- follow
Sec. 7.1.3 (about 30 kN needed on the transitions, Fig. 7.2 / 7.4).
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field, fields
from typing import Callable, Mapping

from bogie_core.contracts import (
    COMMAND_FREE,
    COMMAND_LOCK,
    CONTROLLER,
    JOINT_B_FREE,
    JOINT_B_LOCKED,
    JOINT_B_RESTORING,
    LEVER_SLOTS,
    MODE_CONVENTIONAL,
    MODE_PERFECT_STEERING,
    MODE_RESTORING,
    Variable,
    by_name,
)
from bogie_core.errors import BogieError, ParameterError
from bogie_core.names import BOGIES

__all__ = [
    "BOGIES", "SLOT_BOGIE", "BOGIE_SLOTS", "L0", "INPUT_NAMES", "OUTPUT_NAMES",
    "BogieError", "ParameterError", "ParameterError",
    "RestoringParams", "CurveDetectionParams", "CurvaturePreviewParams",
    "NoState", "DetectorState", "CurveDetectionState", "CurvaturePreviewState",
    "restoring_force", "bogie_locked", "update_detector", "default_inputs", "check_inputs",
    "curve_detection", "always_locked", "always_free", "curvature_preview",
    "Controller", "CURVE_DETECTION", "ALWAYS_LOCKED", "ALWAYS_FREE", "CURVATURE_PREVIEW", "CONTROLLERS",
    "yaw_for_radius", "radius_for_yaw",
]

SLOT_BOGIE = {"L1": "TL", "L2": "TL", "L3": "TR", "L4": "TR"}
BOGIE_SLOTS = {b: tuple(s for s in LEVER_SLOTS if SLOT_BOGIE[s] == b) for b in BOGIES}

L0 = 8.75
"""Half bogie-pivot distance of the thesis vehicles [m] (README 'Reading the model tables')."""

_CONTRACT = by_name(CONTROLLER)
INPUT_NAMES = tuple(v.name for v in CONTROLLER if v.causality == "input")
OUTPUT_NAMES = tuple(v.name for v in CONTROLLER if v.causality == "output")
_REAL_INPUTS = tuple(v.name for v in CONTROLLER if v.causality == "input" and v.type == "Real")
_INT_INPUTS = tuple(v.name for v in CONTROLLER if v.causality == "input" and v.type == "Integer")
_JOINT_B_STATES = (JOINT_B_FREE, JOINT_B_RESTORING, JOINT_B_LOCKED)
_REL_TOL = 1e-9  # relative tolerance of the dwell/delay comparisons (float accumulation of h)


def yaw_for_radius(radius: float, l0: float = L0) -> float:
    """Bogie yaw relative to the carbody on a uniform curve, psi ~= l0 / R [rad] (Sec. 7.1.3).

    Parameters
    ----------
    radius : float
        Curve radius [m].
    l0 : float
        Half bogie-pivot distance [m].
    """
    return l0 / radius


def radius_for_yaw(yaw: float, l0: float = L0) -> float:
    """Curve radius [m] at which the relative yaw is ``yaw`` [rad]: R = l0 / psi."""
    return l0 / yaw


# ------------------------------------------------------------------------------------------ errors
# -------------------------------------------------------------------------------------- parameters
def _param(default, unit, description, check):
    """A parameter field: ``check`` is 'positive' or 'nonnegative'; unit and description go to the FMU."""
    return field(default=default, metadata={"unit": unit, "description": description, "check": check})


def _contract_param(name, check):
    v = _CONTRACT[name]
    return field(default=float(v.start), metadata={"unit": v.unit, "description": v.description, "check": check,
                                                   "contract": True})


def _is_real(value) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


@dataclass(frozen=True)
class RestoringParams:
    """Parameters of the restoring actuator at joint B (the controller contract's parameters).

    Parameters
    ----------
    actuator_capacity : float
        Largest restoring force the actuator can apply at joint B [N] (default 30 kN, Sec. 7.1.3).
    restoring_gain : float
        Restoring force per metre of joint-B displacement d * psi_L [N/m] (default 4e6).
    d : float
        Distance from joint A to joint B [m] (default 0.5, Sec. 7.1.2).

    Raises
    ------
    ParameterError
        Listing every invalid value (non-numeric, non-finite, out of range).
    """

    actuator_capacity: float = _contract_param("actuator_capacity", "positive")
    restoring_gain: float = _contract_param("restoring_gain", "positive")
    d: float = _contract_param("d", "positive")

    def __post_init__(self):
        problems = self._problems()
        if problems:
            raise ParameterError(problems)
        for f in fields(self):
            object.__setattr__(self, f.name, float(getattr(self, f.name)))

    def _problems(self) -> list:
        problems = []
        for f in fields(self):
            value, unit = getattr(self, f.name), f.metadata.get("unit", "")
            if not _is_real(value):
                problems.append(f"{f.name} must be a real number [{unit}], got {value!r}")
            elif not math.isfinite(value):
                problems.append(f"{f.name} must be finite [{unit}], got {value!r}")
            elif f.metadata.get("check") == "positive" and value <= 0:
                problems.append(f"{f.name} must be > 0 [{unit}], got {value!r}")
            elif f.metadata.get("check") == "nonnegative" and value < 0:
                problems.append(f"{f.name} must be >= 0 [{unit}], got {value!r}")
        return problems

    def _valid(self, *names) -> bool:
        """True if every field in ``names`` is a finite real (for the cross-field checks)."""
        return all(_is_real(getattr(self, n)) and math.isfinite(getattr(self, n)) for n in names)


@dataclass(frozen=True)
class CurveDetectionParams(RestoringParams):
    """Parameters of :func:`curve_detection`.

    With l0 = 8.75 m the relative yaw l0 / R crosses the default thresholds at
    R = l0 / unlock_yaw = 1093.75 m (unlock: perfect steering on curves sharper
    than about 1100 m) and R = l0 / relock_yaw = 2187.5 m (relock once the curve
    is gentler than about 2200 m, i.e. on the exit transition).

    Parameters
    ----------
    actuator_capacity, restoring_gain, d : float
        See :class:`RestoringParams`.
    unlock_yaw : float
        |relative yaw| above which a bogie is on a curve [rad] (default 8e-3).
    relock_yaw : float
        |relative yaw| below which a bogie is off the curve [rad] (default 4e-3); must be < unlock_yaw.
    dwell_time : float
        Time the |relative yaw| must stay beyond a threshold before the bogie switches [s] (default 0.5).
    """

    unlock_yaw: float = _param(8e-3, "rad", "curve detection: a bogie unlocks (perfect steering) when its "
                               "|relative yaw| stays above this for dwell_time (8 mrad ~ R = 1094 m with "
                               "l0 = 8.75 m)", "positive")
    relock_yaw: float = _param(4e-3, "rad", "curve detection: a bogie restores and relocks when its "
                               "|relative yaw| stays below this for dwell_time (4 mrad ~ R = 2188 m); "
                               "< unlock_yaw", "positive")
    dwell_time: float = _param(0.5, "s", "curve detection: time the |relative yaw| must stay beyond a "
                               "threshold before the bogie switches", "nonnegative")

    def _problems(self) -> list:
        problems = super()._problems()
        if self._valid("unlock_yaw", "relock_yaw") and not self.relock_yaw < self.unlock_yaw:
            problems.append(f"relock_yaw ({self.relock_yaw!r} rad) must be < unlock_yaw "
                            f"({self.unlock_yaw!r} rad) (hysteresis)")
        return problems


@dataclass(frozen=True)
class CurvaturePreviewParams(RestoringParams):
    """Parameters of :func:`curvature_preview`.

    Parameters
    ----------
    actuator_capacity, restoring_gain, d : float
        See :class:`RestoringParams`.
    unlock_curvature : float
        |curvature_preview| above which the leading bogie unlocks [1/m] (default 1/1500, R < 1500 m).
    relock_curvature : float
        |curvature_preview| below which the leading bogie relocks [1/m] (default 1/3000, R > 3000 m);
        must be < unlock_curvature.
    dwell_distance : float
        Distance travelled with the preview curvature beyond a threshold before the switch [m]
        (default 5 m; the dwell time is dwell_distance / speed).
    speed : float
        Vehicle speed [m/s] (default 30, the vehicle's default); converts distances to times.
    bogie_spacing : float
        Distance between the leading and trailing bogies [m] (default 2 l0 = 17.5 m). The trailing bogie
        repeats the leading bogie's switches bogie_spacing / speed later; 0 switches both together.
    """

    unlock_curvature: float = _param(1.0 / 1500.0, "1/m", "curvature preview: the leading bogie unlocks when "
                                     "|curvature_preview| stays above this for dwell_distance (R < 1500 m)",
                                     "positive")
    relock_curvature: float = _param(1.0 / 3000.0, "1/m", "curvature preview: the leading bogie restores and "
                                     "relocks when |curvature_preview| stays below this for dwell_distance "
                                     "(R > 3000 m); < unlock_curvature", "positive")
    dwell_distance: float = _param(5.0, "m", "curvature preview: distance travelled with |curvature_preview| "
                                   "beyond a threshold before the switch", "nonnegative")
    speed: float = _param(30.0, "m/s", "curvature preview: vehicle speed (converts dwell_distance and "
                          "bogie_spacing into times)", "positive")
    bogie_spacing: float = _param(2.0 * L0, "m", "curvature preview: distance from the leading to the trailing "
                                  "bogie; the trailing bogie repeats the leading one's switches "
                                  "bogie_spacing / speed later", "nonnegative")

    def _problems(self) -> list:
        problems = super()._problems()
        if self._valid("unlock_curvature", "relock_curvature") and not self.relock_curvature < self.unlock_curvature:
            problems.append(f"relock_curvature ({self.relock_curvature!r} 1/m) must be < unlock_curvature "
                            f"({self.unlock_curvature!r} 1/m) (hysteresis)")
        return problems


# ------------------------------------------------------------------------------------------- state
@dataclass(frozen=True)
class NoState:
    """State of a controller without memory (always_locked, always_free)."""

    def to_dict(self) -> dict:
        return {}

    @classmethod
    def from_dict(cls, d: Mapping) -> "NoState":
        return cls()


@dataclass(frozen=True)
class DetectorState:
    """Hysteresis/dwell detector of one bogie.

    Attributes
    ----------
    on_curve : bool
        Current decision: True = on a curve (joint B free).
    elapsed : float
        How long the signal has stayed beyond the threshold that would flip ``on_curve``
        [s for curve_detection, m for curvature_preview]; 0 when it is not beyond it.
    """

    on_curve: bool = False
    elapsed: float = 0.0

    def to_dict(self) -> dict:
        return {"on_curve": bool(self.on_curve), "elapsed": float(self.elapsed)}

    @classmethod
    def from_dict(cls, d: Mapping) -> "DetectorState":
        return cls(bool(d["on_curve"]), float(d["elapsed"]))


@dataclass(frozen=True)
class CurveDetectionState:
    """State of :func:`curve_detection`: one detector per bogie (TL leading, TR trailing)."""

    TL: DetectorState = field(default_factory=DetectorState)
    TR: DetectorState = field(default_factory=DetectorState)

    def to_dict(self) -> dict:
        return {"TL": self.TL.to_dict(), "TR": self.TR.to_dict()}

    @classmethod
    def from_dict(cls, d: Mapping) -> "CurveDetectionState":
        return cls(DetectorState.from_dict(d["TL"]), DetectorState.from_dict(d["TR"]))


@dataclass(frozen=True)
class CurvaturePreviewState:
    """State of :func:`curvature_preview`.

    Attributes
    ----------
    leading : DetectorState
        Detector of the leading bogie (elapsed in m).
    trailing_on_curve : bool
        Current decision of the trailing bogie.
    pending : tuple of (float, bool)
        The leading bogie's switches still to be repeated by the trailing bogie:
        (due time [s], decision), oldest first.
    """

    leading: DetectorState = field(default_factory=DetectorState)
    trailing_on_curve: bool = False
    pending: tuple = ()

    def to_dict(self) -> dict:
        return {"leading": self.leading.to_dict(), "trailing_on_curve": bool(self.trailing_on_curve),
                "pending": [[float(t), bool(on)] for t, on in self.pending]}

    @classmethod
    def from_dict(cls, d: Mapping) -> "CurvaturePreviewState":
        return cls(DetectorState.from_dict(d["leading"]), bool(d["trailing_on_curve"]),
                   tuple((float(t), bool(on)) for t, on in d["pending"]))


# ---------------------------------------------------------------------------------------- building blocks
def restoring_force(params: RestoringParams, lever_angle: float) -> float:
    """Restoring force at joint B [N]: clip(-restoring_gain * d * lever_angle, +-actuator_capacity).

    Parameters
    ----------
    params : RestoringParams
    lever_angle : float
        Lever angle psi_L relative to the bogie frame [rad].

    Returns
    -------
    float
        Force at joint B [N], positive turning the lever positive (so it opposes psi_L).
    """
    force = -params.restoring_gain * params.d * lever_angle
    cap = params.actuator_capacity
    if force > cap:
        return cap
    if force < -cap:
        return -cap
    return force + 0.0  # no -0.0


def bogie_locked(states) -> bool:
    """True if a bogie's joint-B states count as locked: one slot locked and none restoring.

    Parameters
    ----------
    states : iterable of int
        ``jointB_state`` of the bogie's lever slots (0 free, 1 restoring, 2 locked).
    """
    states = tuple(states)
    return JOINT_B_LOCKED in states and JOINT_B_RESTORING not in states


def update_detector(det: DetectorState, level: float, unlock: float, relock: float, dwell: float,
                    increment: float) -> DetectorState:
    """Advance a hysteresis/dwell detector by one step.

    Off the curve, the detector counts how long ``level > unlock``; on the curve, how long
    ``level < relock``. The count restarts at 0 whenever the condition fails, and the decision flips
    (and the count restarts) once it reaches ``dwell``. With the level sampled at the start of each
    step, the decision flips at the first communication point at or after t0 + dwell, t0 being the
    first sample of an unbroken run beyond the threshold.

    Parameters
    ----------
    det : DetectorState
    level : float
        Signal magnitude at the start of the step [rad or 1/m].
    unlock, relock : float
        Thresholds [same unit as level], relock < unlock.
    dwell : float
        Required time or distance beyond the threshold [s or m].
    increment : float
        Time or distance of this step [s or m].

    Returns
    -------
    DetectorState
    """
    beyond = level < relock if det.on_curve else level > unlock
    if not beyond:
        return det if det.elapsed == 0.0 else DetectorState(det.on_curve, 0.0)
    elapsed = det.elapsed + increment
    if elapsed >= dwell * (1.0 - _REL_TOL):
        return DetectorState(not det.on_curve, 0.0)
    return DetectorState(det.on_curve, elapsed)


def default_inputs() -> dict:
    """The contract's input start values (zero yaw/curvature/angles, every joint B locked)."""
    return {n: (float(_CONTRACT[n].start) if _CONTRACT[n].type == "Real" else int(_CONTRACT[n].start))
            for n in INPUT_NAMES}


def check_inputs(inputs: Mapping, t: float = 0.0, h: float = 0.0) -> None:
    """Check the inputs and the step arguments.

    Raises
    ------
    ParameterError
        Listing every missing input, non-finite Real input, unknown joint-B state, and a
        non-finite ``t`` or negative/non-finite ``h``.
    """
    try:  # fast path, run every step: everything present and valid
        if (math.isfinite(t) and math.isfinite(h) and h >= 0
                and all(math.isfinite(inputs[n]) for n in _REAL_INPUTS)
                and all(type(inputs[n]) is int and inputs[n] in _JOINT_B_STATES for n in _INT_INPUTS)):
            return
    except (KeyError, TypeError):
        pass
    problems = []
    if not (_is_real(t) and math.isfinite(t)):
        problems.append(f"t must be a finite time [s], got {t!r}")
    if not (_is_real(h) and math.isfinite(h) and h >= 0):
        problems.append(f"h must be a finite step size >= 0 [s], got {h!r}")
    for name in _REAL_INPUTS:
        if name not in inputs:
            problems.append(f"missing input {name}")
        else:
            value = inputs[name]
            if not (_is_real(value) and math.isfinite(value)):
                problems.append(f"input {name} must be a finite number [{_CONTRACT[name].unit}], got {value!r}")
    for name in _INT_INPUTS:
        if name not in inputs:
            problems.append(f"missing input {name}")
        elif inputs[name] not in _JOINT_B_STATES or isinstance(inputs[name], bool):
            problems.append(f"input {name} must be 0 (free), 1 (restoring) or 2 (locked), got {inputs[name]!r}")
    if problems:
        raise ParameterError(problems)


def _lever_outputs(params: RestoringParams, free_tl: bool, free_tr: bool, inputs: Mapping) -> dict:
    """Commands, restoring forces and modes from the per-bogie decisions (free = perfect steering)."""
    free = {"TL": free_tl, "TR": free_tr}
    out = {}
    for s in LEVER_SLOTS:
        if free[SLOT_BOGIE[s]]:
            out[f"jointB_command_{s}"] = COMMAND_FREE
            out[f"restoring_force_{s}"] = 0.0
        else:
            out[f"jointB_command_{s}"] = COMMAND_LOCK
            out[f"restoring_force_{s}"] = (0.0 if inputs[f"jointB_state_{s}"] == JOINT_B_LOCKED
                                           else restoring_force(params, inputs[f"lever_angle_{s}"]))
    for b in BOGIES:
        if free[b]:
            out[f"mode_{b}"] = MODE_PERFECT_STEERING
        elif bogie_locked(inputs[f"jointB_state_{s}"] for s in BOGIE_SLOTS[b]):
            out[f"mode_{b}"] = MODE_CONVENTIONAL
        else:
            out[f"mode_{b}"] = MODE_RESTORING
    return out


# ------------------------------------------------------------------------------------- controllers
def curve_detection(params: CurveDetectionParams, state: CurveDetectionState, inputs: Mapping, t: float,
                    h: float):
    """Curve detection from the bogie-carbody relative yaw with hysteresis and dwell (Sec. 7.1.3).

    Each bogie decides on its own sensor (``relative_yaw_TL``, ``relative_yaw_TR`` [rad]), so the
    leading bogie enters (and leaves) the curve first: conventional -> (|yaw| > unlock_yaw for
    dwell_time) perfect steering -> (|yaw| < relock_yaw for dwell_time) restoring -> (joints report
    locked) conventional. A curve detected again while restoring frees the bogie again.

    Parameters
    ----------
    params : CurveDetectionParams
    state : CurveDetectionState
    inputs : mapping
        Contract inputs at ``t`` (see :data:`INPUT_NAMES`).
    t : float
        Communication point at the start of the step [s].
    h : float
        Step size [s].

    Returns
    -------
    new_state : CurveDetectionState
    outputs : dict
        Contract outputs at ``t + h``.

    Raises
    ------
    ParameterError
        On missing or invalid inputs.
    """
    check_inputs(inputs, t, h)
    tl = update_detector(state.TL, abs(inputs["relative_yaw_TL"]), params.unlock_yaw, params.relock_yaw,
                         params.dwell_time, h)
    tr = update_detector(state.TR, abs(inputs["relative_yaw_TR"]), params.unlock_yaw, params.relock_yaw,
                         params.dwell_time, h)
    new_state = state if (tl is state.TL and tr is state.TR) else CurveDetectionState(tl, tr)
    return new_state, _lever_outputs(params, tl.on_curve, tr.on_curve, inputs)


def always_locked(params: RestoringParams, state: NoState, inputs: Mapping, t: float, h: float):
    """Conventional vehicle: command 1 (restore, then lock) on every slot, always.

    A lever that starts free is driven back by the restoring force (mode restoring) until the
    vehicle locks it (mode conventional). Parameters, arguments and returns as :func:`curve_detection`.
    """
    check_inputs(inputs, t, h)
    return state, _lever_outputs(params, False, False, inputs)


def always_free(params: RestoringParams, state: NoState, inputs: Mapping, t: float, h: float):
    """Perfect-steering vehicle: command 0 (free) and force 0 on every slot, mode perfect steering.

    Parameters, arguments and returns as :func:`curve_detection` (the inputs are checked but unused).
    """
    check_inputs(inputs, t, h)
    return state, _lever_outputs(params, True, True, inputs)


def curvature_preview(params: CurvaturePreviewParams, state: CurvaturePreviewState, inputs: Mapping, t: float,
                      h: float):
    """Map/preview controller on the track's ``curvature_preview`` [1/m].

    The leading bogie unlocks when |curvature_preview| has stayed above ``unlock_curvature`` over
    ``dwell_distance`` (travelled at ``speed``) and relocks when it has stayed below
    ``relock_curvature`` as long. The trailing bogie repeats each switch of the leading bogie
    ``bogie_spacing / speed`` seconds later (at the first communication point at or after it), when
    it reaches the same point of the track. Restoring/locking as in :func:`curve_detection`.

    Parameters
    ----------
    params : CurvaturePreviewParams
    state : CurvaturePreviewState
    inputs : mapping
        Contract inputs at ``t``.
    t : float
        Communication point at the start of the step [s].
    h : float
        Step size [s].

    Returns
    -------
    new_state : CurvaturePreviewState
    outputs : dict
        Contract outputs at ``t + h``.
    """
    check_inputs(inputs, t, h)
    lead = update_detector(state.leading, abs(inputs["curvature_preview"]), params.unlock_curvature,
                           params.relock_curvature, params.dwell_distance, params.speed * h)
    t_end = t + h
    pending = state.pending
    if lead.on_curve != state.leading.on_curve:
        pending = pending + ((t_end + params.bogie_spacing / params.speed, lead.on_curve),)
    trailing = state.trailing_on_curve
    while pending and t_end >= pending[0][0] - _REL_TOL * max(1.0, abs(pending[0][0])):
        trailing = pending[0][1]
        pending = pending[1:]
    if lead is state.leading and trailing == state.trailing_on_curve and pending is state.pending:
        new_state = state
    else:
        new_state = CurvaturePreviewState(lead, trailing, pending)
    return new_state, _lever_outputs(params, lead.on_curve, trailing, inputs)


# --------------------------------------------------------------------------------- descriptors
@dataclass(frozen=True)
class Controller:
    """Everything a host (an FMU slave, a test, an in-process master) needs to run one controller.

    Attributes
    ----------
    name : str
        Short name (``curve_detection``, ...).
    model_name : str
        FMU model name (``ControllerCurveDetection``, ...).
    description : str
    params_type : type
        Frozen parameter dataclass (validates on construction).
    state_type : type
        Frozen state dataclass with ``to_dict``/``from_dict``.
    step : callable
        ``step(params, state, inputs, t, h) -> (new_state, outputs)``.
    decisions : callable
        ``decisions(state) -> (free_TL, free_TR)``: the current per-bogie decisions.
    """

    name: str
    model_name: str
    description: str
    params_type: type
    state_type: type
    step: Callable
    decisions: Callable

    @property
    def parameter_names(self) -> tuple:
        """All parameter names (contract ones first)."""
        return tuple(f.name for f in fields(self.params_type))

    @property
    def extra_parameters(self) -> tuple:
        """The parameters beyond the contract, as :class:`bogie_core.contracts.Variable` (Real, fixed)."""
        return tuple(Variable(f.name, "Real", "parameter", f.metadata["unit"], f.metadata["description"],
                              f.default)
                     for f in fields(self.params_type) if not f.metadata.get("contract"))

    def make_params(self, values: Mapping | None = None, **overrides):
        """Parameters from a mapping of values (extra keys ignored, missing ones default) and overrides.

        Raises
        ------
        ParameterError
        """
        values = dict(values or {})
        values.update(overrides)
        return self.params_type(**{n: values[n] for n in self.parameter_names if n in values})

    def initial_state(self, params=None):
        """The state at t = 0 (every bogie off the curve: joint B to be locked)."""
        return self.state_type()

    def outputs(self, params, state, inputs: Mapping) -> dict:
        """The outputs for the current state and inputs without stepping (the initial outputs)."""
        check_inputs(inputs)
        free_tl, free_tr = self.decisions(state)
        return _lever_outputs(params, free_tl, free_tr, inputs)

    def state_to_dict(self, state) -> dict:
        """The state as a JSON-serialisable dict (exact: floats round-trip through json)."""
        return state.to_dict()

    def state_from_dict(self, d: Mapping):
        """Inverse of :meth:`state_to_dict`."""
        return self.state_type.from_dict(d)

    def simulate(self, inputs_sequence, h: float, params=None, t0: float = 0.0):
        """Run the step function over a sequence of input dicts (test/convenience helper).

        Parameters
        ----------
        inputs_sequence : iterable of mapping
            Inputs at t0, t0 + h, ...; missing keys take :func:`default_inputs`.
        h : float
            Step size [s].
        params : optional
            Parameters (default: the defaults).
        t0 : float
            Start time [s].

        Returns
        -------
        list of dict
            Outputs at t0 + h, t0 + 2h, ... (time accumulated as t = t + h, like a master).
        """
        params = self.params_type() if params is None else params
        state = self.initial_state(params)
        base = default_inputs()
        t, rows = t0, []
        for u in inputs_sequence:
            state, out = self.step(params, state, {**base, **u}, t, h)
            rows.append(out)
            t = t + h
        return rows


CURVE_DETECTION = Controller(
    "curve_detection", "ControllerCurveDetection",
    "Reconfigurable-mechanism controller: curve detection from the bogie-carbody relative yaw with hysteresis "
    "and dwell, restoring force then lock (Li, thesis, Sec. 7.1.3)",
    CurveDetectionParams, CurveDetectionState, curve_detection,
    lambda s: (s.TL.on_curve, s.TR.on_curve))
ALWAYS_LOCKED = Controller(
    "always_locked", "ControllerAlwaysLocked",
    "Conventional vehicle: joint B always commanded locked (restoring force until the vehicle locks it)",
    RestoringParams, NoState, always_locked, lambda s: (False, False))
ALWAYS_FREE = Controller(
    "always_free", "ControllerAlwaysFree",
    "Perfect-steering vehicle: joint B always commanded free, no restoring force",
    RestoringParams, NoState, always_free, lambda s: (True, True))
CURVATURE_PREVIEW = Controller(
    "curvature_preview", "ControllerCurvaturePreview",
    "Reconfigurable-mechanism controller: map/preview switching on the track curvature ahead with hysteresis "
    "and dwell distance, trailing bogie delayed by bogie_spacing / speed",
    CurvaturePreviewParams, CurvaturePreviewState, curvature_preview,
    lambda s: (s.leading.on_curve, s.trailing_on_curve))

CONTROLLERS = {c.model_name: c for c in (CURVE_DETECTION, ALWAYS_LOCKED, ALWAYS_FREE, CURVATURE_PREVIEW)}
"""FMU model name -> :class:`Controller` (the keys match ``bogie.cosim.build.CONTROLLERS``)."""
