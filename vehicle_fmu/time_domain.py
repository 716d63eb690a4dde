"""Time-domain vehicle with the reconfigurable joint B (the physics of the vehicle FMU).

Equations (Li, thesis, Eq. 2-17 with the curve terms of Eq. 2-19/2-23), in
coordinates q measured from each body's local track frame::

    M q'' + (G(v) + C) q' + N(lambda) q = -E_ext [q + qbar; theta] - C qbar' + F_creep + F_cant + B_irr u

The massless levers' angles theta are algebraic. Per lever, joint B is

- ``free``: theta from the lever's moment balance, with the restoring force F_B
  acting at joint B (arm d): E_tt theta = -E_tq (q + qbar) + d F_B;
- ``restoring``: as free (the controller has commanded a lock and its actuator
  pushes the lever back); it becomes
- ``locked`` once |d theta| <= lock_tolerance (the cored pin of Fig. 7.6 drops
  in): theta is then held at its value; the pin carries T = (E_tq (q + qbar) +
  E_tt theta) / d, and the pin forces of Eq. (7-1) follow from |T|.

Each communication step takes the track inputs as linear within the step
(first-order hold: the values at its start and their slopes over it; zero slopes
hold them, zero-order hold) and the controller's restoring forces as held, and
advances the state with the exact discretisation of the linear system of the
current joint-B configuration (Phi = exp(A h) and the FOH input matrices of
:func:`vehicle_fmu.state_space.discretise_foh`, cached per configuration and
step size): the creep damping 2 f22 / v is far too stiff for explicit small
steps at low speed. Step sizes within :data:`STEP_SIZE_TOLERANCE` (relative) of
one already used share its matrices: hosts step with h = t_next - t, whose last
bits jitter, and a cache keyed on the exact h would rebuild the matrices on
almost every step (the relative error of reusing them is of the order of the
jitter, ~1e-12). A restoring lever that reaches the lock tolerance inside a
step locks there: the step is split at the crossing (found on the lever's joint-B
displacement, linear within the step) and the rest of it runs in the locked
configuration, so the lock time does not depend on the communication step.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: relative difference below which two step sizes share their discretisation
STEP_SIZE_TOLERANCE = 1e-9

from bogie_core.checks import positive_problems
from bogie_core.errors import InstabilityError, ParameterError

from .assembly import build_vehicle, irregularity_input_matrix
from .forcing import cant_deficiency_force, curvature_creep_force
from .state_space import discretise_foh
from .topology import DOF_NAMES, N_DOF

FREE, RESTORING, LOCKED = 0, 1, 2
COMMAND_FREE, COMMAND_LOCK = 0, 1
FRAME_BODIES = ("w1", "w2", "w3", "w4", "TL", "TR")


def lever_slots(vehicle_type: str) -> tuple:
    """Lever index of each slot L1..L4 (None where the vehicle has no lever).

    Model I: L1..L4 = TL outboard, TL inboard, TR outboard, TR inboard.
    Model II: L1 = TL lever, L3 = TR lever.
    """
    if vehicle_type == "model-1":
        return (0, 1, 2, 3)
    if vehicle_type == "model-2":
        return (0, None, 1, None)
    return (None, None, None, None)


def pin_force_coefficients(friction: float, cone_angle: float) -> tuple[float, float]:
    """F_in/T and F_out/T of Li, thesis, Eq. (7-1a), (7-1b) [-]."""
    mu, a = friction, cone_angle
    c_in = mu + (1 + mu) * (mu * math.cos(a) + math.sin(a)) / (math.cos(a) - mu * math.sin(a))
    c_out = mu + (mu * math.cos(a) - math.sin(a)) / (math.cos(a) + mu * math.sin(a))
    return c_in, c_out


def pin_forces(T: float, friction: float, cone_angle: float) -> tuple[float, float]:
    """Forces to push the cored pin in and to pull it out [N] (Li, thesis, Eq. 7-1a, 7-1b).

    Parameters
    ----------
    T : float
        Force of the lever on the pin [N] (its magnitude is used).
    friction : float
        Friction coefficient mu [-].
    cone_angle : float
        Cored angle alpha [rad].
    """
    c_in, c_out = pin_force_coefficients(friction, cone_angle)
    return c_in * abs(T), c_out * abs(T)


@dataclass
class TrackInputs:
    """Route-dependent inputs of one step (all from the track).

    Attributes
    ----------
    curvature_w : ndarray (4,) [1/m]
    cant_deficiency : float [rad]
    frame_yaw, frame_lateral : ndarray (6,)
        Local-frame yaw [rad] and lateral offset [m] of w1..w4, TL, TR relative to the carbody frame.
    frame_yaw_rate, frame_lateral_rate : ndarray (6,) [rad/s, m/s]
    alignment, crosslevel : ndarray (4,) [m]
    """

    curvature_w: np.ndarray
    cant_deficiency: float
    frame_yaw: np.ndarray
    frame_lateral: np.ndarray
    frame_yaw_rate: np.ndarray
    frame_lateral_rate: np.ndarray
    alignment: np.ndarray
    crosslevel: np.ndarray

    @classmethod
    def straight(cls):
        z4, z6 = np.zeros(4), np.zeros(6)
        return cls(z4.copy(), 0.0, z6.copy(), z6.copy(), z6.copy(), z6.copy(), z4.copy(), z4.copy())

    def vector(self) -> np.ndarray:
        """The inputs as one (37,) vector in :data:`INPUT_VECTOR_SLICES` order."""
        return np.concatenate((self.curvature_w, [self.cant_deficiency], self.frame_yaw, self.frame_lateral,
                               self.frame_yaw_rate, self.frame_lateral_rate, self.alignment, self.crosslevel))

    @classmethod
    def from_vector(cls, u: np.ndarray) -> "TrackInputs":
        """Views into a (37,) vector in :data:`INPUT_VECTOR_SLICES` order."""
        sl = INPUT_VECTOR_SLICES
        return cls(u[sl["curvature_w"]], float(u[4]), u[sl["frame_yaw"]], u[sl["frame_lateral"]],
                   u[sl["frame_yaw_rate"]], u[sl["frame_lateral_rate"]], u[sl["alignment"]], u[sl["crosslevel"]])


#: Where each field of :class:`TrackInputs` sits in the (37,) input vector (the vehicle FMU's real inputs
#: in contract order: curvature w1..w4, cant deficiency, then per body w1..w4, TL, TR the frame yaw,
#: lateral offset, yaw rate and lateral rate, then alignment and cross-level w1..w4).
INPUT_VECTOR_SLICES = {"curvature_w": slice(0, 4), "cant_deficiency": slice(4, 5), "frame_yaw": slice(5, 11),
                       "frame_lateral": slice(11, 17), "frame_yaw_rate": slice(17, 23),
                       "frame_lateral_rate": slice(23, 29), "alignment": slice(29, 33), "crosslevel": slice(33, 37)}
N_INPUTS = 37
_ALIGNMENT = INPUT_VECTOR_SLICES["alignment"]
_CURVATURE = INPUT_VECTOR_SLICES["curvature_w"]
_FRAME_YAW_TL = INPUT_VECTOR_SLICES["frame_yaw"].start + 4  # bodies w1..w4, TL, TR


INPUT_LIMITS = {  # plausible ranges of the route inputs: beyond them the input is refused as out of range
    "curvature": 0.1,         # 1/m (radius >= 10 m)
    "cant_deficiency": 0.5,   # rad
    "frame_yaw": 1.0,         # rad
    "frame_lateral": 10.0,    # m
    "irregularity": 0.1,      # m (alignment, cross-level)
}


_VALID_COMMANDS = {COMMAND_FREE, COMMAND_LOCK}
# the limits over the (37,) input vector; the frame rates are only required to be finite
_LIMIT_VECTOR = np.concatenate(([INPUT_LIMITS["curvature"]] * 4, [INPUT_LIMITS["cant_deficiency"]],
                                [INPUT_LIMITS["frame_yaw"]] * 6, [INPUT_LIMITS["frame_lateral"]] * 6,
                                [np.inf] * 12, [INPUT_LIMITS["irregularity"]] * 8))


def input_problems(inputs, commands, restoring_forces) -> list:
    """Every out-of-range input of one step (empty when all are acceptable).

    ``inputs`` is a :class:`TrackInputs` or its (37,) vector. Commands must be 0 (free) or 1 (lock); the
    route inputs must lie within :data:`INPUT_LIMITS`, their rates and the restoring forces [N] be finite.
    """
    # fast path (every step): one vectorised comparison
    u = inputs.vector() if isinstance(inputs, TrackInputs) else np.asarray(inputs, dtype=float)
    # (conservative: anything it does not pass goes to the element-wise checks below)
    if (bool((np.abs(u) <= _LIMIT_VECTOR).all()) and set(commands) <= _VALID_COMMANDS
            and math.isfinite(math.fsum(restoring_forces))):
        return []
    inputs = TrackInputs.from_vector(u)
    problems = []
    checks = (("curvature_w", inputs.curvature_w, INPUT_LIMITS["curvature"], "1/m"),
              ("frame_yaw", inputs.frame_yaw, INPUT_LIMITS["frame_yaw"], "rad"),
              ("frame_lateral", inputs.frame_lateral, INPUT_LIMITS["frame_lateral"], "m"),
              ("alignment", inputs.alignment, INPUT_LIMITS["irregularity"], "m"),
              ("crosslevel", inputs.crosslevel, INPUT_LIMITS["irregularity"], "m"))
    for name, values, unit in (("frame_yaw_rate", inputs.frame_yaw_rate, "rad/s"),
                               ("frame_lateral_rate", inputs.frame_lateral_rate, "m/s")):
        for i, v in enumerate(np.asarray(values, float)):
            if not math.isfinite(v):
                problems.append(f"input {name}[{i}] = {v!r} {unit} is not finite")
    for name, values, limit, unit in checks:
        for i, v in enumerate(np.asarray(values, float)):
            if not abs(v) <= limit:
                problems.append(f"input {name}[{i}] = {v!r} {unit} is out of range (|value| <= {limit:g})")
    if not abs(inputs.cant_deficiency) <= INPUT_LIMITS["cant_deficiency"]:
        problems.append(f"input cant_deficiency = {inputs.cant_deficiency!r} rad is out of range "
                        f"(|value| <= {INPUT_LIMITS['cant_deficiency']:g})")
    for slot, c in enumerate(commands):
        if c not in (COMMAND_FREE, COMMAND_LOCK):
            problems.append(f"input jointB_command_L{slot + 1} = {c!r} is out of range (0 free, 1 lock)")
    for slot, f in enumerate(restoring_forces):
        if not math.isfinite(f):
            problems.append(f"input restoring_force_L{slot + 1} = {f!r} N is not finite")
    return problems


class VehicleSimulator:
    """Steps the vehicle through time with joint-B logic; the physics of the vehicle FMU.

    Parameters
    ----------
    params : VehicleParameters
    speed : float
        Forward speed [m/s], > 0.
    conicity : float
        Equivalent conicity [-], > 0.
    initial_joint_b : int
        FREE (0) or LOCKED (2) for every lever at t = 0.
    lock_tolerance : float
        Joint-B displacement d*|theta| below which a restoring lever locks [m].
    divergence_limit : float
        |wheelset lateral displacement| that stops the run as unstable [m].
    """

    def __init__(self, params, speed, conicity, initial_joint_b=LOCKED, lock_tolerance=0.5e-3,
                 divergence_limit=0.05):
        problems = positive_problems((("speed", speed), ("conicity", conicity), ("lock_tolerance", lock_tolerance),
                                      ("divergence_limit", divergence_limit)))
        if initial_joint_b not in (FREE, LOCKED):
            problems.append(f"initial_joint_b must be 0 (free) or 2 (locked), got {initial_joint_b!r}")
        if problems:
            raise ParameterError(problems)
        self.params = params
        self.speed = float(speed)
        self.conicity = float(conicity)
        self.lock_tolerance = float(lock_tolerance)
        self.divergence_limit = float(divergence_limit)
        self.model = build_vehicle(params, "free")
        m = self.model
        self.n_levers = m.n_levers
        self.slots = lever_slots(params.vehicle_type)
        self._slot_of_lever = [slot for lever in range(self.n_levers) for slot, lv in enumerate(self.slots)
                               if lv == lever]  # the contract slot (L1..L4) of each lever
        E = m.E_ext
        self._Eqq, self._Eqt, self._Ett = E[:N_DOF, :N_DOF], E[:N_DOF, N_DOF:], E[N_DOF:, N_DOF:]
        self._K_creep = m.N(self.conicity)
        self._D = m.G(self.speed) + m.C
        self._Minv = 1.0 / np.diag(m.M)
        self._B_irr = irregularity_input_matrix(params, self.conicity)
        self._row_names = m.element_names
        self._stroke_rows = np.array([m.a[m.element_names.index(n), :] for n in (
            "primary_lateral_w1", "primary_lateral_w2", "primary_lateral_w3", "primary_lateral_w4",
            "secondary_lateral_TL", "secondary_lateral_TR")])
        p = params
        self._points = np.array([p.l_end, p.l0, 0.0, -p.l0, -p.l_end])
        self._stroke_q = self._stroke_rows[:, :N_DOF].copy()  # strokes = rows @ [q + qbar, theta]
        self._stroke_theta = self._stroke_rows[:, N_DOF:].copy()
        self._cache = {}
        self._step_sizes = []  # distinct step sizes seen (each within STEP_SIZE_TOLERANCE of only itself)
        self._last_h = self._last_states = self._last_cfg = None  # the configuration of the last step
        self._out_matrices = None  # see _output_matrix
        # constant force patterns (forces are linear in the inputs)
        self._creep_unit = np.stack([curvature_creep_force(p, np.eye(4)[i]) for i in range(4)], axis=1)  # (17, 4)
        self._cant_unit = cant_deficiency_force(p, 1.0)
        self._y_idx = np.array([0, 2, 4, 6, 8, 11])   # lateral coordinates of w1..w4, TL, TR
        self._psi_idx = np.array([1, 3, 5, 7, 9, 12])  # yaw coordinates of w1..w4, TL, TR
        # the local-frame offsets qbar = S_frame u and their rates S_rate u from the (37,) input vector, and
        # the part of the input force that does not depend on joint B: Q = (G_u_fixed - E_eff S_frame) u + ...
        sl = INPUT_VECTOR_SLICES
        self._S_frame, S_rate = np.zeros((N_DOF, N_INPUTS)), np.zeros((N_DOF, N_INPUTS))
        for S, yaw, lateral in ((self._S_frame, sl["frame_yaw"], sl["frame_lateral"]),
                                (S_rate, sl["frame_yaw_rate"], sl["frame_lateral_rate"])):
            S[self._psi_idx, np.arange(yaw.start, yaw.stop)] = 1.0
            S[self._y_idx, np.arange(lateral.start, lateral.stop)] = 1.0
        self._stroke_u = self._stroke_q @ self._S_frame  # qbar = S_frame u
        self._G_u_fixed = -m.C @ S_rate
        self._G_u_fixed[:, sl["curvature_w"]] += self._creep_unit
        self._G_u_fixed[:, sl["cant_deficiency"]] += self._cant_unit[:, None]
        self._G_u_fixed[:, sl["alignment"]] += self._B_irr[:, 0::2]
        self._G_u_fixed[:, sl["crosslevel"]] += self._B_irr[:, 1::2]
        self.commands = np.zeros(self.n_levers, dtype=int)
        self._pin_c = pin_force_coefficients(p.pin_friction, p.pin_cone_angle)
        # state
        self.x = np.zeros(2 * N_DOF)
        self.lever_state = np.full(self.n_levers, initial_joint_b, dtype=int)
        self.theta_lock = np.zeros(self.n_levers)
        self.theta = np.zeros(self.n_levers)
        self.restoring = np.zeros(self.n_levers)
        self._pin_T = np.zeros(self.n_levers)
        self._pin_inputs = None  # what the locked levers' pin forces are computed from, when an output asks
        self.inputs = TrackInputs.straight()
        self._du = None  # slopes of the track inputs over the coming step (None: held)
        self._last_commands = None
        self._xdot = np.zeros(2 * N_DOF)
        self._rate_inputs = None

    # ------------------------------------------------------------------ configuration matrices
    def _canonical_step(self, h):
        """The step size already used that ``h`` is within STEP_SIZE_TOLERANCE of, else ``h`` (remembered)."""
        for known in self._step_sizes:
            if abs(h - known) <= STEP_SIZE_TOLERANCE * known:
                return known
        self._step_sizes.append(h)
        return h

    def _configuration(self, h, cache=True):
        """Matrices of the current joint-B configuration for a step of h [s]; cached when ``cache``.

        The configuration of the last step is checked first (the common case); step sizes within
        :data:`STEP_SIZE_TOLERANCE` of one already used share its matrices (:meth:`_canonical_step`).
        ``cache=False`` (the parts of a step split where a lever locks) builds them for this h only.
        """
        h = float(h)
        states = self.lever_state.tobytes()
        if cache and states == self._last_states and abs(h - self._last_h) <= STEP_SIZE_TOLERANCE * self._last_h:
            return self._last_cfg
        key = None
        if cache:
            h = self._canonical_step(h)
            key = ((self.lever_state == LOCKED).tobytes(), h)
            cfg = self._cache.get(key)
            if cfg is not None:
                self._last_h, self._last_states, self._last_cfg = h, states, cfg
                return cfg
        free = np.array([s != LOCKED for s in self.lever_state], dtype=bool)
        locked = ~free
        any_free, any_locked = bool(free.any()), bool(locked.any())
        Eqq, Eqt, Ett = self._Eqq, self._Eqt, self._Ett
        d = self.params.d
        n = N_DOF
        if any_free:
            Ef_inv = np.linalg.inv(Ett[np.ix_(free, free)])
            gain = -np.linalg.solve(Ett[np.ix_(free, free)], Eqt[:, free].T)  # theta_free per unit (q + qbar)
            E_eff = Eqq + Eqt[:, free] @ gain
            # force on q per unit d*F_B and per unit locked theta (through the free levers' balance)
            force_FB = -Eqt[:, free] @ Ef_inv
        else:
            E_eff = Eqq.copy()
            force_FB = np.zeros((N_DOF, 0))
        A = np.zeros((2 * n, 2 * n))
        A[:n, n:] = np.eye(n)
        A[n:, :n] = -self._Minv[:, None] * (self._K_creep + E_eff)
        A[n:, n:] = -self._Minv[:, None] * self._D
        B = np.zeros((2 * n, n))
        B[n:, :] = np.diag(self._Minv)
        Phi, Gamma, Gamma1 = discretise_foh(A, B, h)
        # the force is linear in the (37,) input vector u: Q = G_u u + force_FB d F_B - E_ql theta_lock,
        # so one step is x <- Phi x + (Gamma G_u) u + (Gamma1 G_u) (u_end - u) + ... (first-order hold of the
        # track inputs, the restoring force and locked angles held; the matrices per configuration, built once)
        G_u = self._G_u_fixed - E_eff @ self._S_frame
        E_ql = Eqt[:, locked].copy()
        cfg = {"h": h, "free": free, "any_free": any_free, "any_locked": any_locked,
               "free_idx": np.flatnonzero(free), "locked_idx": np.flatnonzero(locked),
               "E_eff": E_eff, "force_FB": force_FB, "E_ql": E_ql, "A": A, "B": B, "G_u": G_u,
               "Phi": Phi, "Gamma_u": Gamma @ G_u, "Gamma_du": Gamma1 @ G_u, "Gamma_FB": Gamma @ force_FB * d,
               "Gamma_L": -Gamma @ E_ql}
        if any_free:
            # lever balance of the free levers: theta_f = gain (q + qbar) + Ef^-1 d F_B, qbar = S_frame u
            cfg.update(theta_x=gain, theta_u=gain @ self._S_frame, theta_r=Ef_inv * d)
        if any_locked:
            # pin force of the locked levers: T = (E_lq (q + qbar) + E_ll theta_lock) / d
            pin_x = Eqt[:, locked].T / d
            cfg.update(pin_x=pin_x, pin_u=pin_x @ self._S_frame, pin_l=Ett[np.ix_(locked, locked)] / d)
        if cache:
            self._cache[key] = cfg
            self._last_h, self._last_states, self._last_cfg = h, states, cfg
        return cfg

    # ------------------------------------------------------------------ stepping
    @property
    def inputs(self) -> TrackInputs:
        """The track inputs held over the current step."""
        if self._inputs is None:
            self._inputs = TrackInputs.from_vector(self._u)
        return self._inputs

    @inputs.setter
    def inputs(self, value: TrackInputs):
        self._inputs = value
        self._u = value.vector()

    def set_inputs(self, inputs: TrackInputs, commands, restoring_forces):
        """Set the track inputs, per-slot joint-B commands and restoring forces [N] for the next step."""
        self.set_input_vector(inputs.vector(), commands, restoring_forces)
        self._inputs = inputs

    def set_input_vector(self, u: np.ndarray, commands, restoring_forces, slopes=None):
        """:meth:`set_inputs` with the track inputs as one (37,) vector (:data:`INPUT_VECTOR_SLICES`).

        ``slopes`` (37,) are the inputs' rates over the coming step [unit/s] (first-order hold: the inputs
        reach u + h slopes at its end); None or zeros hold them (zero-order hold).
        """
        self._u = u
        self._du = slopes  # None: held
        self._inputs = None  # TrackInputs views, made when asked for
        slot_of = self._slot_of_lever
        lever_commands = [commands[s] for s in slot_of]
        self.restoring = np.array([restoring_forces[s] for s in slot_of], dtype=float)
        # the same commands again change no lever state (a freed lever stays free, a commanded one is
        # restoring or locked): applied when they change, or when the states were restored
        if lever_commands != self._last_commands:
            self.commands = np.array(lever_commands, dtype=int)
            self._last_commands = lever_commands
            self._apply_commands()

    def _apply_commands(self):
        for i in range(self.n_levers):
            if self.commands[i] == COMMAND_FREE:
                self.lever_state[i] = FREE
            elif self.lever_state[i] == FREE:
                self.lever_state[i] = RESTORING

    def step(self, h: float):
        """Advance one communication step of ``h`` seconds.

        The track inputs go linearly from u to u + h slopes (first-order hold; zero slopes hold them), the
        restoring forces and the locked angles are held. A restoring lever whose joint-B displacement d theta
        enters the lock tolerance inside the step locks at that instant (the step is split there); afterwards
        the inputs are those at the end of the step.
        """
        self._finish_step(self._advance_step(h))

    def _advance_step(self, h: float):
        """The state after h [s] (:meth:`step` without its lever update and divergence test); returns the
        configuration at the end of the step."""
        u, du = self._u, self._du
        if RESTORING in self.lever_state.tolist():
            x, u_end, cfg, restoring, theta_lock = self._step_with_locking(h, u, du)
        else:
            x, u_end, cfg, restoring, theta_lock = self._advance(self._configuration(h), self.x, u, du, h)
        self.x = x
        self._u, self._inputs = u_end, None
        self._rate_inputs = (cfg, u_end, restoring, theta_lock)  # x' = A x + B Q, only when an output needs it
        return cfg

    def _finish_step(self, cfg):
        """The levers' angles, pin forces and locking at the state of the step just made, then the divergence
        test (named after configuration ``cfg``)."""
        self._update_levers(*self._rate_inputs)
        limit = self.divergence_limit
        if not all(abs(y) <= limit for y in self.x[0:8:2].tolist()):  # also catches NaN
            raise InstabilityError(self._instability_message(cfg))

    def _advance(self, cfg, x, u, du, h):
        """x after h [s] from x with the inputs u + s du (0 <= s <= h), in configuration ``cfg``."""
        x = cfg["Phi"] @ x + cfg["Gamma_u"] @ u
        u_end = u
        if du is not None:
            x += cfg["Gamma_du"] @ (h * du)
            u_end = u + h * du
        restoring, theta_lock = self._held(cfg)
        if restoring is not None:
            x += cfg["Gamma_FB"] @ restoring
        if theta_lock is not None:
            x += cfg["Gamma_L"] @ theta_lock
        return x, u_end, cfg, restoring, theta_lock

    def _free_lever_angles(self, cfg, x, u):
        """Angles [rad] of the free (and restoring) levers at state x and inputs u, in cfg["free_idx"] order."""
        return (cfg["theta_x"] @ x[:N_DOF] + cfg["theta_u"] @ u
                + cfg["theta_r"] @ self.restoring[cfg["free_idx"]])

    def _step_with_locking(self, h, u, du):
        """:meth:`step` when a lever is restoring: split the step where a lever enters the lock tolerance."""
        d, tol = self.params.d, self.lock_tolerance
        x, t_done, full = self.x, 0.0, True
        while True:
            cfg = self._configuration(h - t_done, cache=full)
            free = cfg["free_idx"]
            theta_a = self._free_lever_angles(cfg, x, u) if cfg["any_free"] else None
            x_b, u_b, cfg, restoring, theta_lock = self._advance(cfg, x, u, du, h - t_done)
            events = []  # (fraction of the rest of the step, lever)
            if cfg["any_free"]:
                theta_b = self._free_lever_angles(cfg, x_b, u_b)
                for j, lever in enumerate(free):
                    if self.lever_state[lever] != RESTORING:
                        continue
                    a, b = abs(d * theta_a[j]), abs(d * theta_b[j])
                    if a <= tol:
                        events.append((0.0, lever, theta_a[j]))
                    elif b <= tol or theta_a[j] * theta_b[j] < 0:  # entered the band, or passed through it
                        span = a - b if theta_a[j] * theta_b[j] >= 0 else a + b
                        events.append(((a - tol) / span, lever, None))
            if not events:
                return x_b, u_b, cfg, restoring, theta_lock
            fraction, lever, theta_now = min(events)
            s = fraction * (h - t_done)
            if s > 1e-12 * h:  # advance to the crossing, then lock there
                cfg_s = self._configuration(s, cache=False)
                x, u, cfg_s, _, _ = self._advance(cfg_s, x, u, du, s)
                theta_now = self._free_lever_angles(cfg_s, x, u)[list(cfg_s["free_idx"]).index(lever)]
                t_done += s
                full = False
            self.lever_state[lever] = LOCKED
            self.theta_lock[lever] = theta_now
            if t_done >= h * (1 - 1e-12):
                cfg = self._configuration(h, cache=True)  # the locked configuration at the end of the step
                return x, u, cfg, *self._held(cfg)

    def _held(self, cfg):
        restoring = self.restoring[cfg["free_idx"]] if cfg["any_free"] else None
        theta_lock = self.theta_lock[cfg["locked_idx"]] if cfg["any_locked"] else None
        return restoring, theta_lock

    def _update_levers(self, cfg, u, restoring, theta_lock):
        """Lever angles [rad] and pin forces [N] at the new state: the free levers' balance
        theta_f = Ef^-1 (-E_fq (q + qbar) + d F_B), the locked levers' pin force (E_lq (q + qbar) + E_ll theta)/d;
        qbar = S_frame u, all as matrices of the configuration."""
        q = self.x[:N_DOF]
        if restoring is not None:
            free = cfg["free_idx"]
            self.theta[free] = cfg["theta_x"] @ q + cfg["theta_u"] @ u + cfg["theta_r"] @ restoring
            self._pin_T[free] = 0.0
        if theta_lock is not None:
            locked = cfg["locked_idx"]
            self.theta[locked] = theta_lock
            self._pin_inputs = (cfg, q, u, theta_lock)  # pin forces: outputs only, computed when asked for
        else:
            self._pin_inputs = None

    @property
    def pin_T(self) -> np.ndarray:
        """Force of each lever on its pin [N] (zero when not locked), at the end of the last step."""
        if self._pin_inputs is not None:
            cfg, q, u, theta_lock = self._pin_inputs
            self._pin_T[cfg["locked_idx"]] = cfg["pin_x"] @ q + cfg["pin_u"] @ u + cfg["pin_l"] @ theta_lock
            self._pin_inputs = None
        return self._pin_T

    @pin_T.setter
    def pin_T(self, value):
        self._pin_T = np.asarray(value, dtype=float)
        self._pin_inputs = None

    def _instability_message(self, cfg):
        w, V = np.linalg.eig(cfg["A"])
        i = int(np.argmax(w.real))
        x = np.abs(V[:N_DOF, i])
        dof = DOF_NAMES[int(np.argmax(x))]
        kind = "oscillatory" if abs(w[i].imag) > 1e-9 else "divergent"
        locked = "locked" if not cfg["free"].any() else ("free" if cfg["free"].all() else "partly locked")
        freq = abs(w[i].imag) / (2 * math.pi)
        return (f"unstable vehicle: response grew beyond {self.divergence_limit:g} m at speed "
                f"{self.speed * 3.6:.1f} km/h, conicity {self.conicity:g} (joint B {locked}); least stable mode "
                f"{kind}, eigenvalue real part {w[i].real:+.3g} 1/s, {freq:.2f} Hz, dominated by {dof}")

    # ------------------------------------------------------------------ outputs
    @property
    def xdot(self) -> np.ndarray:
        """State rates at the end of the last step [m/s, rad/s, m/s^2, rad/s^2]."""
        if self._rate_inputs is not None:
            cfg, u, restoring, theta_lock = self._rate_inputs
            Q = cfg["G_u"] @ u
            if restoring is not None:
                Q += cfg["force_FB"] @ (self.params.d * restoring)
            if theta_lock is not None:
                Q -= cfg["E_ql"] @ theta_lock
            xdot = cfg["A"] @ self.x
            xdot[N_DOF:] += self._Minv * Q  # B Q, B = [0; M^-1]
            self._xdot = xdot
            self._rate_inputs = None
        return self._xdot

    FAST_OUTPUT_NAMES = ([f"lateral_displacement_w{i}" for i in range(1, 5)]
                         + [f"attack_angle_w{i}" for i in range(1, 5)]
                         + [f"lever_angle_L{i}" for i in range(1, 5)] + [f"jointB_state_L{i}" for i in range(1, 5)]
                         + ["relative_yaw_TL", "relative_yaw_TR"])

    def fast_outputs(self) -> dict:
        """The outputs a master typically exchanges or monitors every step (cheap subset of :meth:`outputs`)."""
        return dict(zip(self.FAST_OUTPUT_NAMES, self.fast_output_values()))

    def fast_output_values(self) -> list:
        """:meth:`fast_outputs` as a list in :attr:`FAST_OUTPUT_NAMES` order."""
        q = self.x
        u = self._u
        y = (q[0:8:2] - u[_ALIGNMENT]).tolist()  # from the actual track centre
        psi = q[1:8:2].tolist()
        angle = [0.0] * 4
        state = [FREE] * 4
        theta, lever_state = self.theta.tolist(), self.lever_state.tolist()
        for slot, lever in enumerate(self.slots):
            if lever is not None:
                angle[slot] = theta[lever]
                state[slot] = lever_state[lever]
        rel = [float(q[9] + u[_FRAME_YAW_TL] - q[15]), float(q[12] + u[_FRAME_YAW_TL + 1] - q[15])]
        return y + psi + angle + state + rel

    OUTPUT_NAMES = (list(DOF_NAMES)
                    + [f"lateral_displacement_w{i}" for i in range(1, 5)] + [f"attack_angle_w{i}" for i in range(1, 5)]
                    + [f"creepage_w{i}" for i in range(1, 5)] + [f"flange_margin_w{i}" for i in range(1, 5)]
                    + [f"lever_angle_L{i}" for i in range(1, 5)] + [f"jointB_state_L{i}" for i in range(1, 5)]
                    + [f"jointB_force_L{i}" for i in range(1, 5)] + [f"pin_force_in_L{i}" for i in range(1, 5)]
                    + [f"pin_force_out_L{i}" for i in range(1, 5)] + [f"acceleration_{c}" for c in "ABCDE"]
                    + [f"stroke_primary_w{i}" for i in range(1, 5)]
                    + ["stroke_secondary_TL", "stroke_secondary_TR", "relative_yaw_TL", "relative_yaw_TR"])

    def output_vector(self) -> np.ndarray:
        """Every output in :attr:`OUTPUT_NAMES` order (joint-B states as floats)."""
        return np.array(self.output_values(), dtype=float)

    def _output_matrix(self):
        """The outputs linear in z = [x, u, theta]: (46, 34 + 37 + n_levers) rows of q, y_rel, psi, xi_x, xi_y,
        strokes and the relative yaws (built once; the accelerations come from the state rates)."""
        p, n = self.params, N_DOF
        nz = 2 * n + N_INPUTS + self.n_levers
        ux, ut = 2 * n, 2 * n + N_INPUTS  # where u and theta start in z
        C = np.zeros((46, nz))
        C[0:17, 0:n] = np.eye(n)                                          # q
        for i in range(4):
            C[17 + i, 2 * i] = 1.0                                        # y_rel = y_w - alignment
            C[17 + i, ux + _ALIGNMENT.start + i] = -1.0
            C[21 + i, 2 * i + 1] = 1.0                                    # psi
            C[25 + i] = (self.conicity / p.r0) * C[17 + i]                # xi_x
            C[25 + i, ux + _CURVATURE.start + i] += p.a0
            C[25 + i, n + 2 * i + 1] += p.a0 / self.speed
            C[29 + i, n + 2 * i] = 1.0 / self.speed                       # xi_y = y_w' / v - psi
            C[29 + i, 2 * i + 1] = -1.0
        C[33:39, 0:n] = self._stroke_q                                    # strokes
        C[33:39, ux:ut] = self._stroke_u
        C[33:39, ut:] = self._stroke_theta
        for row, (bogie, yaw) in enumerate(((9, _FRAME_YAW_TL), (12, _FRAME_YAW_TL + 1))):  # relative yaws
            C[39 + row, bogie], C[39 + row, ux + yaw], C[39 + row, 15] = 1.0, 1.0, -1.0
        acc = np.zeros((5, n))
        acc[:, 14], acc[:, 15], acc[:, 16] = 1.0, self._points, -p.h0
        return C[:41], acc

    def output_values(self) -> list:
        """Every output in :attr:`OUTPUT_NAMES` order as a list (joint-B states as ints)."""
        if self._out_matrices is None:
            self._out_matrices = self._output_matrix()
        C, C_acc = self._out_matrices
        w = C @ np.concatenate((self.x, self._u, self.theta))
        acc = C_acc @ self.xdot[N_DOF:]
        y_rel, xi_x, xi_y = w[17:21], w[25:29], w[29:33]
        slot_angle, slot_state, slot_force = [0.0] * 4, [FREE] * 4, [0.0] * 4
        pin_in, pin_out = [0.0] * 4, [0.0] * 4
        theta, states, restoring = self.theta.tolist(), self.lever_state.tolist(), self.restoring.tolist()
        pin = self.pin_T.tolist() if LOCKED in states else None
        c_in, c_out = self._pin_c
        for slot, lever in enumerate(self.slots):
            if lever is None:  # unused slot (Model II L2/L4): zeros, as the contract says
                continue
            state = states[lever]
            slot_angle[slot] = theta[lever]
            slot_state[slot] = state
            if state == LOCKED:
                slot_force[slot] = pin[lever]
                pin_in[slot], pin_out[slot] = c_in * abs(pin[lever]), c_out * abs(pin[lever])
            else:
                slot_force[slot] = restoring[lever]
        flange_margin = self.params.flange_clearance - np.abs(y_rel)
        return (w[:25].tolist() + np.hypot(xi_x, xi_y).tolist() + flange_margin.tolist()
                + slot_angle + slot_state + slot_force + pin_in + pin_out + acc.tolist() + w[33:41].tolist())

    def outputs(self) -> dict:
        """Everything the vehicle FMU reports, by contract variable name."""
        return dict(zip(self.OUTPUT_NAMES, self.output_values()))

    # ------------------------------------------------------------------ state
    def get_state(self) -> dict:
        """A copy of everything that evolves (for fmi2GetFMUstate)."""
        return {"x": self.x.copy(), "xdot": self.xdot.copy(), "lever_state": self.lever_state.copy(),
                "theta_lock": self.theta_lock.copy(), "theta": self.theta.copy(), "pin_T": self.pin_T.copy(),
                "restoring": self.restoring.copy()}

    def set_state(self, state: dict):
        self.x = np.array(state["x"], dtype=float)
        self._xdot = np.array(state["xdot"], dtype=float)
        self._rate_inputs = None
        self.lever_state = np.array(state["lever_state"], dtype=int)
        self._last_commands = None  # apply the next commands to the restored states
        self.theta_lock = np.array(state["theta_lock"], dtype=float)
        self.theta = np.array(state["theta"], dtype=float)
        self.pin_T = np.array(state["pin_T"], dtype=float)
        self.restoring = np.array(state["restoring"], dtype=float)
