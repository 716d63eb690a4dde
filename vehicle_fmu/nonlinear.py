"""Time integration of the vehicle with nonlinear wheel-rail contact (issue 12).

Method: **exponential integrator with an implicit first-order-hold contact correction** (an exponential
trapezoidal rule, "ETD2" of Cox & Matthews, J. Comput. Phys. 176 (2002) 430-455, made implicit). The
equations are split into the linear model of the thesis and a correction on the wheelsets::

    x' = A x + B_u u + B_c dQ(x, u),       dQ = Q_nonlinear(x, u) - Q_linear(x, u)

A (34 x 34) is the linear state matrix at the speed and small-amplitude conicity (it holds the stiff creep
damping 2 f22 / v), dQ the 2 n_w contact forces (lateral force, yaw moment of each wheelset) of the
nonlinear contact (:class:`vehicle_fmu.contact.WheelsetContact`) less the thesis's linear ones. Over a step
of h the linear part is integrated exactly (matrix exponential) and dQ is taken linear in time between its
values at the start and the end of the step::

    x[k+1] = Phi x[k] + Gamma_u u[k] + (Gamma0 - Gamma1) dQ[k] + Gamma1 dQ[k+1]

(Phi = e^{Ah}, Gamma0, Gamma1 the zero- and first-order-hold integrals of :func:`discretise_foh`). The end
value dQ[k+1] = dQ(x[k+1]) makes the step implicit; it depends only on the 4 n_w wheelset coordinates and
rates z = S x, and z on it through z = S x_pred + S Gamma1 dQ[k+1], so each step solves for the 2 n_w end
values (8 for the vehicle) by Newton's method (:meth:`ImplicitContactStepper.complete`):

- dQ and its **analytic Jacobian** (block-diagonal over the wheelsets) come from one pass over plain Python
  floats (:meth:`vehicle_fmu.contact.WheelsetContact.correction_terms`): for four wheelsets that costs a
  fraction of the same arithmetic as numpy calls on (4,) arrays, whose cost is the per-call overhead;
- the 8 x 8 Newton matrix I - J S Gamma1 is factorised by LAPACK (getrf/getrs, without np.linalg's
  overhead); the **first guess** solves the step's equations with dQ linearised about the start of the step
  with the last step's Jacobian, reusing its factorised matrix, so a step usually needs one or two
  evaluations; a step whose Newton update is below :data:`LINEAR_UPDATE_TOLERANCE` takes the update
  without another evaluation;
- in :class:`NonlinearVehicleSimulator` the start value dQ[k] is the last step's end value (evaluated at
  the state x[k] and the inputs at the end of that step), not evaluated again: with first-order-hold inputs
  the two differ by rounding, and a small difference is carried over by the Jacobian, a larger one (the
  jumps of zero-order-hold inputs) evaluated.

**Re-linearisation** (default of :class:`NonlinearVehicleIntegrator`): the same equations are written as
x' = (A + B_c J_ref S) x + B_u u + B_c (dQ - J_ref z) with J_ref the contact's Jacobian at a recent state,
renewed (one matrix exponential) when the Jacobian has moved by more than :data:`RELINEARISE_TOLERANCE`.
The stiff part of the contact (the flange spring, the creep damping that saturation removes at low speed)
is then integrated exactly and the implicit correction only carries the slowly varying remainder.

Properties:

- with the linear contact dQ = 0 and the step is the exact discretisation of the linear model: the
  integrator follows :class:`vehicle_fmu.time_domain.VehicleSimulator` to 1e-12 of the response (rounding of
  two matrix exponentials; tested), and :class:`NonlinearVehicleSimulator` without a contact model *is* the
  linear simulator, bit for bit (tested);
- stable at any h in the stiff limit (creep damping of A far larger than 1/h): the plain scheme then
  reduces to implicit Euler on the slow part, never a small-step explicit loop;
- step-size convergence (tests/test_nonlinear.py, errors against a 0.25 ms reference over 0.3 s): on a
  hunting transient at 320 km/h (plain scheme) the error falls ~3.4x a halving (second order); on a curve
  entry at 40 km/h onto R = 150 m with repeated flange impacts, where the plain scheme degrades to first
  order with numerical damping of the flange bounce (errors 7.0, 5.0, 3.6, 1.6 mm at h = 4, 2, 1, 0.5 ms),
  the re-linearised one gives 1.7, 0.42, 0.16, 0.07 mm (4x, 2.7x, 2.3x a halving; the flange force is only
  continuous, so second order is not reached across impacts). :class:`NonlinearVehicleSimulator` with
  first-order-hold route inputs (the end value reused as the next start value), entering the default
  route's transition at 80 km/h: 3.0x and 4.1x a halving at 8, 4, 2 ms (tested);
- cost (benchmarks/bench_nonlinear.py, section 3): see the benchmark; the analytic Jacobian, the reuse and
  the linearised first guess left the trajectories of the finite-difference version within 1.2e-9 m on the
  curve entry above, 3e-13 m on the hunting run and 1e-12 m for the simulator on a uniform curve.
"""
from __future__ import annotations

import math

import numpy as np
import scipy.linalg

from bogie_core.checks import positive_problems
from bogie_core.errors import InstabilityError, ModelError, ParameterError

from .contact import (
    ContactParameters,
    WheelsetContact,
    linear_contact,
    nonlinear_contact,
    static_wheel_load,
)
from .state_space import discretise_foh, force_input_matrix, state_matrix
from .time_domain import INPUT_VECTOR_SLICES, VehicleSimulator
from .topology import N_DOF

_CURVATURE_W, _ALIGNMENT_W = INPUT_VECTOR_SLICES["curvature_w"], INPUT_VECTOR_SLICES["alignment"]

NEWTON_TOLERANCE = 1e-10   # relative residual of the wheelset coordinates at which Newton stops [-]
NEWTON_MAX_ITERATIONS = 25
RELINEARISE_TOLERANCE = 0.1  # relative Jacobian change that triggers a new linearisation [-]
# relative Newton step below which dQ is updated from its Jacobian instead of evaluated again [-]: the error
# is second order in the step, ~1e-8 relative; measured on a hunting run, the states move by 8e-10 of their
# size against the fully converged Newton solution, and on the default route with FRA class-6 irregularities
# at 10 ms by 1.5e-10 (a 10 ms step's own error there is ~5e-3), far below the step's truncation error
LINEAR_UPDATE_TOLERANCE = 1e-4
# Newton steps up to this relative size are taken in full, without the line search's residual norms, in the
# first PLAIN_NEWTON_ITERATIONS iterations of a step (the line search then guards against the flange's kink)
PLAIN_NEWTON_STEP = 0.1
PLAIN_NEWTON_ITERATIONS = 2


class ContactCorrection:
    """dQ = Q_nonlinear - Q_linear on each wheelset, and its block-diagonal Jacobian.

    Parameters
    ----------
    contact : WheelsetContact
        The nonlinear contact.
    conicity : float
        The linear model's conicity lambda [-] (the small-amplitude conicity of ``contact``).
    speed : float
        v [m/s], > 0.
    """

    def __init__(self, contact: WheelsetContact, conicity: float, speed: float):
        self.contact = contact
        self.params = contact.params
        self.conicity = float(conicity)
        self.speed = float(speed)

    def __call__(self, Z, curvature, alignment):
        """(dF_y, dM_z) [N, N*m] for Z = (y, psi, y', psi') of each wheelset.

        Parameters
        ----------
        Z : ndarray (4, n_w) or (4, n_w, k)
            Wheelset lateral displacement (from its local frame) [m], yaw [rad] and their rates.
        curvature, alignment : ndarray (n_w,)
            Track curvature [1/m] and alignment (track-centre offset) [m] at each wheelset.

        One state (Z of shape (4, n_w)) goes through the scalar kernel (:meth:`evaluate`), a batch through
        the vectorised :meth:`WheelsetContact.correction_forces`; the two agree to rounding (tested).
        """
        if Z.ndim == 2:
            nw = Z.shape[1]
            F, _ = self.evaluate(Z.reshape(-1).tolist(), np.broadcast_to(curvature, (nw,)).tolist(),
                                 np.broadcast_to(alignment, (nw,)).tolist(), jacobian=False)
            return np.array(F).reshape(2, nw)
        curvature, alignment = np.asarray(curvature)[:, None], np.asarray(alignment)[:, None]
        return np.stack(self.contact.correction_forces(Z[0] - alignment, Z[1], Z[2], Z[3], self.speed, curvature,
                                                       self.conicity))

    def steps(self) -> np.ndarray:
        """Finite-difference steps for y [m], psi [rad], y' [m/s], psi' [rad/s]."""
        v = self.speed
        return np.array([1e-8, 1e-8, 1e-8 * v, 1e-8 * v / self.params.a0])

    def jacobian_scales(self) -> np.ndarray:
        """Typical size of each entry of d(dQ)/dZ, shape (2, 4) (rows F_y, M_z; columns y, psi, y', psi').

        The flange stiffness and the linear model's creep coefficients (Li, thesis, Eq. 2-13):
        F_y: k_f, 2 f22, 2 f22 / v, 2 a0 f22 / v; M_z: 2 a0 f11 lambda / r0, 2 a0 f11, 2 a0 f11 / v,
        2 a0^2 f11 / v.
        """
        p, v = self.params, self.speed
        kf = self.contact.contact.flange_stiffness
        return np.array([[kf, 2 * p.f22, 2 * p.f22 / v, 2 * p.a0 * p.f22 / v],
                         [2 * p.a0 * p.f11 * self.conicity / p.r0, 2 * p.a0 * p.f11, 2 * p.a0 * p.f11 / v,
                          2 * p.a0 ** 2 * p.f11 / v]])

    def evaluate(self, z, curvature, alignment, jacobian=True):
        """dQ and its analytic Jacobian on plain floats (:meth:`WheelsetContact.correction_terms`).

        ``z`` the 4 n_w wheelset coordinates (all y, then psi, y', psi'), ``curvature`` and ``alignment``
        n_w floats each. Returns (dQ list of 2 n_w: dF_y then dM_z; Jacobian list of 8 n_w or None).
        """
        return self.contact.correction_terms(z, self.speed, curvature, alignment, self.conicity, jacobian)

    def value_and_jacobian(self, Z, curvature, alignment):
        """dQ (2, n_w) and d(dQ)/dZ (2, 4, n_w) (analytic, :meth:`evaluate`) at Z (4, n_w)."""
        Z = np.asarray(Z, float)
        nw = Z.shape[1]
        F, J = self.evaluate(Z.reshape(-1).tolist(), np.broadcast_to(curvature, (nw,)).tolist(),
                             np.broadcast_to(alignment, (nw,)).tolist())
        return np.array(F).reshape(2, nw), np.array(J).reshape(nw, 2, 4).transpose(1, 2, 0).copy()


class ImplicitContactStepper:
    """One step of the implicit exponential integrator (see the module docstring).

    The system x' = A x + B_u u + B_c dQ(z), z = S x, is integrated as::

        x' = A_ref x + B_u u + B_c g(z),   A_ref = A + B_c J_ref S,   g(z) = dQ(z) - J_ref z

    exactly the same equations for any J_ref. J_ref = 0 is the plain scheme; with a
    ``relinearise_tolerance`` J_ref follows the contact's Jacobian: whenever the Jacobian at the end of a step
    differs from J_ref by more than the tolerance (relative to :meth:`ContactCorrection.jacobian_scales`) it
    becomes the new J_ref and the step matrices are recomputed (one matrix exponential). The stiff part of
    the contact (flange spring, creep damping reduced by saturation at low speed) is then in the exactly
    integrated part and g stays slowly varying, so the implicit first-order hold is accurate to second
    order instead of degrading to implicit Euler.

    Parameters
    ----------
    A : ndarray (2n, 2n)
        Linear state matrix.
    force_input : ndarray (2n, n)
        State rates per unit generalised force (:func:`vehicle_fmu.state_space.force_input_matrix`).
    h : float
        Step [s].
    wheelset_dofs : sequence of (int, int)
        (y, psi) coordinate index of each wheelset.
    input_matrix : ndarray (2n, m), optional
        B_u of the inputs u, held over each step (zero-order hold); default none.
    relinearise_tolerance : float or None
        See above; None keeps J_ref = 0.
    """

    def __init__(self, A, force_input, h, wheelset_dofs, input_matrix=None, relinearise_tolerance=None):
        if not (isinstance(h, (int, float)) and math.isfinite(h) and h > 0):
            raise ParameterError(f"step size must be > 0 s, got {h!r}")
        n = A.shape[0] // 2
        iy = np.array([w[0] for w in wheelset_dofs])
        ipsi = np.array([w[1] for w in wheelset_dofs])
        nw = len(iy)
        self.n_wheelsets = nw
        self.iy, self.ipsi = iy, ipsi
        self.z_index = np.concatenate((iy, ipsi, n + iy, n + ipsi))  # Z rows y, psi, y', psi'
        self.A = np.asarray(A, float)
        self.Bc = force_input[:, np.concatenate((iy, ipsi))]  # columns: F_y of each wheelset, then M_z
        self.Bu = np.zeros((2 * n, 0)) if input_matrix is None else np.asarray(input_matrix, float)
        self.h = float(h)
        self.relinearise_tolerance = relinearise_tolerance
        # where the (2, 4, n_w) block Jacobian goes in the full (2 n_w, 4 n_w) one
        i, j, w = np.meshgrid(np.arange(2), np.arange(4), np.arange(nw), indexing="ij")
        self._j_rows, self._j_cols = (i * nw + w).reshape(-1), (j * nw + w).reshape(-1)
        # the same places, flat, in the order of the kernel's Jacobian list (wheelset, row, column)
        w, i, j = np.meshgrid(np.arange(nw), np.arange(2), np.arange(4), indexing="ij")
        self._j_flat = ((i * nw + w) * (4 * nw) + j * nw + w).reshape(-1)
        self._getrf, self._getrs = scipy.linalg.get_lapack_funcs(("getrf", "getrs"), (np.zeros((1, 1)),))
        self.J_ref = np.zeros((2, 4, nw))
        self.relinearisations = 0
        self.last_jacobian = None  # the contact Jacobian of the last step's last Newton iteration (kernel list)
        self._scale_floor = {}
        self._shift = None
        J_full = np.zeros((2 * nw, 4 * nw))  # the Newton iteration's full Jacobian (zeros off the blocks)
        self._J_buffer = (J_full.reshape(-1), J_full)
        self._predictor = None  # the last Newton matrix's LU factors (its Jacobian is in _J_buffer)
        self._predictor_source = None  # the kernel Jacobian list they were made from
        self._discretise()

    def _full(self, J):
        out = np.zeros((2 * self.n_wheelsets, 4 * self.n_wheelsets))
        out[self._j_rows, self._j_cols] = J.reshape(-1)
        return out

    def _full_from_kernel(self, J):
        out = np.zeros(8 * self.n_wheelsets * self.n_wheelsets)
        out[self._j_flat] = J
        return out.reshape(2 * self.n_wheelsets, 4 * self.n_wheelsets)

    def _discretise(self):
        Jf = self._full(self.J_ref)
        A_ref = self.A.copy()
        A_ref[:, self.z_index] += self.Bc @ Jf
        # one matrix exponential for the contact columns (zero- and first-order hold) and the held inputs
        nc = self.Bc.shape[1]
        Phi, G0, G1 = discretise_foh(A_ref, np.hstack((self.Bc, self.Bu)), self.h)
        self.Phi = Phi
        self.Gamma_u = G0[:, nc:]  # of the inputs (zero-order hold)
        G0, G1 = G0[:, :nc], G1[:, :nc]
        self.G_start = G0 - G1   # weight of g[k]
        self.G_end = G1          # weight of g[k+1]
        self.S_G_end = self.G_end[self.z_index]
        self.S_G_start = self.G_start[self.z_index]
        self.G_both = np.hstack((self.G_start, self.G_end))  # x[k+1] = x_linear + G_both [g[k]; g[k+1]]
        self._Jref_full = Jf
        self._relinearised = bool(np.any(self.J_ref))
        # Newton matrix of the unknown g[k+1] is I - (J - J_ref) S Gamma1: its constant part
        self._newton_base = np.eye(2 * self.n_wheelsets) + Jf @ self.S_G_end
        self._predictor = self._predictor_source = None

    def prime(self, J):
        """Make the first guess of the next step (see :meth:`complete`) from the contact Jacobian ``J`` (a
        kernel list, e.g. the last step's :attr:`last_jacobian`), or take the start value as the guess
        (J None). The predictor then depends only on J: a run restored from a saved state repeats it."""
        if J is None:
            self._predictor = self._predictor_source = None
            return
        J_flat, J_full = self._J_buffer
        J_flat[self._j_flat] = J
        lu, piv, info = self._getrf(self._newton_base - J_full @ self.S_G_end)
        self._predictor = (lu, piv) if info == 0 else None
        self._predictor_source = J

    def _input_shift(self, speed):
        """(4 n_w, 2 n_w): the change of z that acts on the contact as a change of the inputs (curvature of
        each wheelset, then alignment) does: alignment enters as y - alignment, curvature as a0 kappa beside
        a0 psi'/v (so as v kappa on psi')."""
        entry = self._shift
        if entry is None or entry[0] != speed:
            nw = self.n_wheelsets
            E = np.zeros((4 * nw, 2 * nw))
            E[3 * nw + np.arange(nw), np.arange(nw)] = speed
            E[np.arange(nw), nw + np.arange(nw)] = -1.0
            entry = self._shift = (speed, E)
        return entry[1]

    def _floor(self, correction):
        """Scale floors of z (1 mm, 1 mrad and their rates at speed v), per correction (its speed)."""
        key = id(correction)
        entry = self._scale_floor.get(key)
        if entry is None or entry[0] is not correction:
            entry = (correction, np.repeat(correction.steps() * 1e5, self.n_wheelsets).tolist())
            self._scale_floor[key] = entry
        return entry[1]

    def step(self, x, u, dQ_start, correction: ContactCorrection, curvature, alignment, dQ_guess=None):
        """Advance x[k] -> x[k+1] with inputs u held; returns (x[k+1], dQ[k+1]).

        Newton's method (see :meth:`complete`) on the 2 n_w end values g[k+1] = dQ[k+1] - J_ref z[k+1] of
        r(g) = g - dQ(z(g)) + J_ref z(g), z(g) = S x_pred + S Gamma1 g, with the contact's analytic Jacobian
        (:meth:`ContactCorrection.evaluate`).

        Parameters
        ----------
        x : ndarray (2n,)
        u : ndarray (m,) or None
        dQ_start : ndarray (2, n_w)
            dQ at x[k] and the inputs of this step.
        dQ_guess : ndarray (2, n_w), optional
            First guess of dQ[k+1] (e.g. extrapolated from the last two steps); default the linearised
            prediction of :meth:`complete` (dQ[k] on the first step, or after :meth:`prime` with None).

        Raises
        ------
        ModelError
            Newton's method does not converge.
        """
        x_linear = self.Phi @ x
        if u is not None and self.Gamma_u.shape[1]:
            x_linear += self.Gamma_u @ u
        return self.complete(x_linear, x[self.z_index], dQ_start, correction, curvature, alignment, dQ_guess)

    def complete(self, x_linear, z_start, dQ_start, correction: ContactCorrection, curvature, alignment,
                 dQ_guess=None, curvature_end=None, alignment_end=None):
        """:meth:`step` from the linear part x_linear = Phi x[k] + Gamma_u u[k] computed elsewhere.

        z_start are the wheelset coordinates of x[k] (``x[k][z_index]``). Used by
        :class:`NonlinearVehicleSimulator`, whose linear part is the linear simulator's own step, with the
        track's curvature and alignment at the end of the step (``curvature_end``, ``alignment_end``; default
        those at its start) for dQ[k+1].

        Newton's method on the 2 n_w end values g = g[k+1] = dQ[k+1] - J_ref z[k+1]: with
        z(g) = z_pred + S Gamma1 g (z_pred = S (x_linear + (Gamma0 - Gamma1) g[k])) the residual is
        r(g) = g - dQ(z(g)) + J_ref z(g). Each iteration evaluates dQ and its analytic Jacobian J once
        (:meth:`ContactCorrection.evaluate`; the first at the guessed g), solves
        (I - (J - J_ref) S Gamma1) dg = r (8 x 8 for the vehicle; LAPACK getrf/getrs) and stops when the
        step's change of z, S Gamma1 dg, is at most :data:`LINEAR_UPDATE_TOLERANCE` of the scale of z
        (|z| with floors of 1 mm, 1 mrad and their rates at speed v): g - dg is then the solution to an
        error second order in the step (~1e-8 relative), so a step with a good first guess costs one
        evaluation. A larger step is damped by backtracking on the residual (the flange's kink and the creep
        saturation can make a full step overshoot); a residual at most :data:`NEWTON_TOLERANCE` of the scale
        also stops the iteration.

        Returns (x[k+1], dQ[k+1]); the Jacobian of the last iteration is left in :attr:`last_jacobian`.
        """
        nw = self.n_wheelsets
        relinearised = self._relinearised
        Jr = self._Jref_full
        g_start = dQ_start.reshape(-1)
        if relinearised:
            g_start = g_start - Jr @ z_start
        z_pred = x_linear[self.z_index] + self.S_G_start @ g_start
        SG = self.S_G_end
        J_flat, J_full = self._J_buffer
        curvature = curvature.tolist() if isinstance(curvature, np.ndarray) else list(curvature)
        alignment = alignment.tolist() if isinstance(alignment, np.ndarray) else list(alignment)
        curvature_end = curvature if curvature_end is None else (
            curvature_end.tolist() if isinstance(curvature_end, np.ndarray) else list(curvature_end))
        alignment_end = alignment if alignment_end is None else (
            alignment_end.tolist() if isinstance(alignment_end, np.ndarray) else list(alignment_end))
        predictor = self._predictor
        if dQ_guess is None and predictor is not None:
            # first guess: the step's equations with dQ linearised about the start, dQ[k] + J (z - z[k]),
            # the inputs' change included (alignment enters as y - alignment, curvature beside psi'/v), with
            # the last step's Jacobian and the factorised Newton matrix that goes with it
            w = z_pred - z_start
            if curvature_end != curvature or alignment_end != alignment:
                w += self._input_shift(correction.speed) @ np.subtract(curvature_end + alignment_end,
                                                                       curvature + alignment)
            rhs = g_start + J_full @ w if not relinearised else dQ_start.reshape(-1) + J_full @ w
            if relinearised:
                rhs -= Jr @ z_pred
            g = self._getrs(*predictor, rhs)[0]
        else:
            g = (dQ_start if dQ_guess is None else dQ_guess).reshape(-1)
            if relinearised:
                g = g - Jr @ z_pred
        z = z_pred + SG @ g  # z from the guessed end value
        zl = z.tolist()
        floor = self._floor(correction)
        inverse_scale = [1.0 / (abs(a) + f) for a, f in zip(zl, floor)]
        curvature, alignment = curvature_end, alignment_end
        evaluate = correction.evaluate
        F, J = evaluate(zl, curvature, alignment)
        r = g - F
        if relinearised:
            r += Jr @ z
        getrf, getrs, j_flat, newton_base = self._getrf, self._getrs, self._j_flat, self._newton_base
        for iteration in range(NEWTON_MAX_ITERATIONS):
            J_flat[j_flat] = J
            lu, piv, info = getrf(newton_base - J_full @ SG)
            if info != 0:
                raise ModelError(f"the implicit contact step met a singular Newton matrix (h = {self.h:g} s, "
                                 f"speed {correction.speed:g} m/s); try a smaller step")
            dg = getrs(lu, piv, r)[0]
            self._predictor = (lu, piv)
            dz = SG @ dg
            step = max([abs(d) * s for d, s in zip(dz.tolist(), inverse_scale)])
            if step <= LINEAR_UPDATE_TOLERANCE:
                # a small last step: the end value follows from the Jacobian (the error is second order in
                # dz, see LINEAR_UPDATE_TOLERANCE), saving an evaluation
                g = g - dg
                z = z - dz
                break
            if step <= PLAIN_NEWTON_STEP and iteration < PLAIN_NEWTON_ITERATIONS:
                # a moderate step early on: the full Newton step, without the line search's residual norms
                z, g = z - dz, g - dg
                F, J = evaluate(z.tolist(), curvature, alignment)
                r = g - F
                if relinearised:
                    r += Jr @ z
                continue
            norm = max([abs(a) * s for a, s in zip((SG @ r).tolist(), inverse_scale)])
            if norm <= NEWTON_TOLERANCE:
                g = np.array(F) - Jr @ z if relinearised else np.array(F)
                break
            # backtracking: the flange's kink and the creep saturation can make a full step overshoot
            t = 1.0
            for _ in range(8):
                z_try, g_try = z - t * dz, g - t * dg
                F, J = evaluate(z_try.tolist(), curvature, alignment)
                r = g_try - F
                if relinearised:
                    r += Jr @ z_try
                if max([abs(a) * s for a, s in zip((SG @ r).tolist(), inverse_scale)]) < norm:
                    break
                t *= 0.5
            z, g = z_try, g_try
        else:
            raise ModelError(f"the implicit contact step did not converge in {NEWTON_MAX_ITERATIONS} Newton "
                             f"iterations (h = {self.h:g} s, speed {correction.speed:g} m/s); try a smaller step")
        x_new = x_linear + self.G_both @ np.concatenate((g_start, g))
        self.last_jacobian = self._predictor_source = J
        dQ_end = g + Jr @ z if relinearised else g
        if self.relinearise_tolerance is not None:
            # J of the last Newton step (within one Newton step of the solution): enough for a 10 % test
            Jb = np.array(J).reshape(nw, 2, 4).transpose(1, 2, 0)
            s = correction.jacobian_scales()[:, :, None]
            if np.max(np.abs(Jb - self.J_ref) / s) > self.relinearise_tolerance:
                self.J_ref = Jb.copy()
                self.relinearisations += 1
                self._discretise()
        return x_new, dQ_end.reshape(2, nw)


class NonlinearVehicleIntegrator:
    """The 17-DOF vehicle with nonlinear contact on a straight or uniformly curved track (analysis use).

    Equations: the linear model of :mod:`vehicle_fmu.assembly` in one joint-B state (levers condensed or
    held as in ``model``), with a constant generalised force ``force`` (e.g. the curve terms
    -E qbar + F_creep + F_cant of :mod:`vehicle_fmu.forcing`), plus the contact correction of
    :class:`ContactCorrection`. Method: :class:`ImplicitContactStepper` (module docstring). Time is
    t0 + n h.

    Parameters
    ----------
    model : VehicleModel
    speed : float
        v [m/s], > 0.
    conicity : float
        Small-amplitude conicity lambda [-] of the linear part (that of ``contact``).
    contact : WheelsetContact
    h : float
        Step [s].
    force : ndarray (17,), optional
        Generalised force [N, N*m], held (changed with :meth:`set_forcing`).
    wheelset_curvature : ndarray (4,) or float
        Curvature at each wheelset [1/m] (the contact's curvature creepage; the linear curving creep force
        -2 a0^2 f11 kappa must be in ``force``).
    divergence_limit : float
        |wheelset lateral displacement| beyond which the run stops as diverging [m].
    wheelset_dofs : sequence of (int, int), optional
        (y, psi) coordinate index of each wheelset; default the vehicle's four. With it, ``model`` may be
        any linear rail system with ``M``, ``C``, ``E``, ``G0`` and ``N(conicity)``
        (e.g. :class:`vehicle_fmu.assembly.LinearRailSystem`, one wheelset on springs).
    relinearise_tolerance : float or None
        Of :class:`ImplicitContactStepper` (default :data:`RELINEARISE_TOLERANCE`; None: never).
    """

    def __init__(self, model, speed, conicity, contact: WheelsetContact, h, force=None, wheelset_curvature=0.0,
                 divergence_limit=0.1, wheelset_dofs=None, relinearise_tolerance=RELINEARISE_TOLERANCE):
        problems = positive_problems((("speed", speed), ("conicity", conicity), ("h", h)))
        if problems:
            raise ParameterError(problems)
        self.model = model
        self.speed = float(speed)
        self.h = float(h)
        A = state_matrix(model, speed, conicity)
        Bf = force_input_matrix(model)
        n = model.M.shape[0]
        dofs = [(2 * i, 2 * i + 1) for i in range(4)] if wheelset_dofs is None else list(wheelset_dofs)
        F = np.zeros(n) if force is None else np.asarray(force, float)
        if F.shape != (n,):
            raise ParameterError(f"force must have shape ({n},), got {F.shape}")
        self._force = F.copy()
        # the generalised force enters as held inputs (zero-order hold over each step)
        self.stepper = ImplicitContactStepper(A, Bf, h, dofs, input_matrix=Bf,
                                              relinearise_tolerance=relinearise_tolerance)
        self.correction = ContactCorrection(contact, conicity, speed)
        nw = len(dofs)
        self.curvature = np.broadcast_to(np.asarray(wheelset_curvature, float), (nw,)).copy()
        self.alignment = np.zeros(nw)
        self.divergence_limit = float(divergence_limit)
        self.x = np.zeros(2 * n)
        self._dQ = self._dQ_previous = None
        self.steps_taken = 0

    @property
    def time(self) -> float:
        """Time since the start or the last :meth:`set_state`, steps_taken * h [s]."""
        return self.steps_taken * self.h

    def _wheelset_z(self, x):
        return x[self.stepper.z_index].reshape(4, -1)

    def step(self):
        """Advance one step of h."""
        if self._dQ is None:
            self._dQ = self.correction(self._wheelset_z(self.x), self.curvature, self.alignment)
        guess = None if self._dQ_previous is None else 2.0 * self._dQ - self._dQ_previous
        self._dQ_previous = self._dQ
        self.x, self._dQ = self.stepper.step(self.x, self._force, self._dQ, self.correction, self.curvature,
                                             self.alignment, guess)
        self.steps_taken += 1
        if not np.abs(self.x[self.stepper.iy]).max() <= self.divergence_limit:
            raise InstabilityError(f"wheelset lateral displacement beyond {self.divergence_limit:g} m at "
                                   f"{self.speed:g} m/s")

    def set_forcing(self, force=None, wheelset_curvature=None, alignment=None):
        """Change the held generalised force (17,) [N, N*m], the wheelsets' curvature [1/m] or alignment [m]
        from the next step on (e.g. along a route)."""
        if force is not None:
            F = np.asarray(force, float)
            if F.shape != self._force.shape:
                raise ParameterError(f"force must have shape {self._force.shape}, got {F.shape}")
            self._force = F.copy()
        if wheelset_curvature is not None:
            self.curvature = np.broadcast_to(np.asarray(wheelset_curvature, float), self.curvature.shape).copy()
        if alignment is not None:
            self.alignment = np.broadcast_to(np.asarray(alignment, float), self.alignment.shape).copy()
        self._dQ = self._dQ_previous = None  # dQ at the start of the next step sees the new inputs

    def set_state(self, x):
        """Set the state [q, q'] (34,) [m, rad, m/s, rad/s] (time restarts at 0)."""
        self.x = np.array(x, dtype=float)
        self._dQ = self._dQ_previous = None
        self.steps_taken = 0

    def run(self, n_steps: int, record_every: int = 1) -> np.ndarray:
        """Take ``n_steps`` steps; return the states after every ``record_every``-th step, (m, 34).

        Row j is the state at t = (j + 1) * record_every * h after the start of this call.
        """
        out = np.empty((n_steps // record_every, self.x.size))
        j = 0
        for k in range(1, n_steps + 1):
            self.step()
            if k % record_every == 0:
                out[j] = self.x
                j += 1
        return out

    def contact_forces(self, x=None):
        """The contact quantities (:class:`vehicle_fmu.contact.WheelsetContactForces`) at state x."""
        x = self.x if x is None else np.asarray(x, float)
        Z = self._wheelset_z(x)
        return self.correction.contact.forces(Z[0] - self.alignment, Z[1], Z[2], Z[3], self.speed, self.curvature)


class NonlinearVehicleSimulator(VehicleSimulator):
    """:class:`vehicle_fmu.time_domain.VehicleSimulator` with the nonlinear contact (the vehicle FMU's physics
    for ``contact = nonlinear``).

    Each step is the linear simulator's own step (exact discretisation of the current joint-B configuration
    with the route inputs held, lever logic and all) completed by the implicit contact correction of
    :class:`ImplicitContactStepper` (module docstring) on the same configuration's state matrix (plain scheme,
    J_ref = 0, one stepper cached per configuration and step size, like the linear matrices). The wheelsets'
    creepages see the route's curvature and alignment inputs; the cross-level input acts through the linear
    model's term (Li, thesis, Eq. 2-13c) only; the end value dQ[k+1] sees those at the end of the step
    (u + h slopes with first-order hold) and is this step's start value at the next step (see
    :meth:`_start_value`; assigning a new ``x`` array or :meth:`set_state` without the saved end value makes
    it evaluated again). After the correction the lever angles and pin forces are evaluated at the corrected
    state (once a step); a lever's locking test within the step itself sees the linear prediction (it acts
    from the next step, as in the linear simulator). :meth:`get_state` holds what the next step reuses, so a
    restored run repeats the uninterrupted one bit for bit.

    Parameters
    ----------
    params, speed, conicity, initial_joint_b, lock_tolerance, divergence_limit :
        As :class:`VehicleSimulator` (``conicity`` is the small-amplitude conicity).
    contact : ContactParameters or None
        The nonlinear contact's parameters; None gives the linear model, and then every step is exactly
        (bit for bit) the linear simulator's.
    substeps : int
        Internal steps per communication step with the contact (inputs held over all of them): the plain
        scheme is first order with numerical damping of flange impacts at low speed when h is long against
        the flange's period (~60 ms), see the module docstring; e.g. 5 substeps of a 10 ms step.
    """

    def __init__(self, params, speed, conicity, contact: ContactParameters | None = None, substeps: int = 1,
                 **kwargs):
        if not (isinstance(substeps, int) and substeps >= 1):
            raise ParameterError(f"substeps must be an integer >= 1, got {substeps!r}")
        super().__init__(params, speed, conicity, **kwargs)
        self.substeps = substeps
        self.contact_parameters = contact
        self.wheelset_contact = None if contact is None else nonlinear_contact(params, conicity, contact)
        self.correction = None if contact is None else ContactCorrection(self.wheelset_contact, conicity, speed)
        self._static_wheel_load = None  # Q [N] of wheel_forces() with the linear contact, computed once
        self._dQ = np.zeros((2, 4))
        # what the last step's end value dQ[k+1] was evaluated at (see _start_value); None: not reusable
        self._dQ_x = self._dQ_inputs = self._dQ_jacobian = None
        self.contact_evaluations_saved = 0  # steps whose dQ[k] came from the last step (diagnostics)
        # state rates per unit (F_y w1..w4, M_z w1..w4): the same in every joint-B configuration
        self._contact_input = force_input_matrix(self.model)[:, np.r_[0:8:2, 1:8:2]]
        self._reuse_floor = (1e-3, 1e-3 * self.speed / params.a0)  # scale floors of y [m] and psi' [rad/s]

    @staticmethod
    def _stepper(cfg):
        # one stepper per configuration of the linear simulator's cache, kept in it: the same (canonical) step
        # size as the configuration's matrices, so a host's jittered steps share it (never keyed on the exact h)
        stepper = cfg.get("contact_stepper")
        if stepper is None:
            stepper = cfg["contact_stepper"] = ImplicitContactStepper(cfg["A"], cfg["B"], cfg["h"],
                                                                       [(2 * i, 2 * i + 1) for i in range(4)])
        return stepper

    def _wheelset_inputs(self):
        u = self._u
        return u[INPUT_VECTOR_SLICES["curvature_w"]], u[INPUT_VECTOR_SLICES["alignment"]]

    def step(self, h: float):
        """Advance one communication step of ``h`` seconds with the inputs held (see the class docstring)."""
        if self.correction is None:
            return super().step(h)
        if self.substeps == 1:
            return self._contact_step(h)
        hs = h / self.substeps
        for _ in range(self.substeps):
            self._contact_step(hs)

    def _start_value(self, z_start, inputs):
        """dQ[k] at the state x[k] and the inputs of this step (curvature w1..w4, alignment w1..w4, floats).

        The last step's end value dQ[k+1] was evaluated at this very state, with the inputs at the end of
        that step (u + h slopes): with first-order-hold inputs these are this step's inputs to rounding, and
        it is reused. When the inputs differ (zero-order hold along a route, a host that changed them), it is
        carried over by its Jacobian (alignment enters as y - alignment, curvature as a0 kappa beside
        a0 psi'/v) if every change is at most :data:`LINEAR_UPDATE_TOLERANCE` of the scale of y (|y|, at
        least 1 mm) and of v kappa against psi' (|psi'|, at least 1 mrad v / a0): the error is second order
        in the change, as the Newton iteration's own last update. Otherwise dQ[k] is evaluated.
        """
        if self._dQ_x is self.x and self._dQ_inputs is not None:
            old = self._dQ_inputs
            if inputs == old:
                self.contact_evaluations_saved += 1
                return self._dQ
            J, v, tol = self._dQ_jacobian, self.speed, LINEAR_UPDATE_TOLERANCE
            fy, fpd = self._reuse_floor
            z = z_start.tolist()
            delta = [0.0] * 8
            small = True
            for w in range(4):
                d_kappa, d_align = inputs[w] - old[w], inputs[4 + w] - old[4 + w]
                if (abs(d_align) > tol * (abs(z[w]) + fy)
                        or abs(v * d_kappa) > tol * (abs(z[12 + w]) + fpd)):
                    small = False
                    break
                for i in (0, 1):  # dF_y, dM_z
                    delta[4 * i + w] = -J[8 * w + 4 * i] * d_align + v * J[8 * w + 4 * i + 3] * d_kappa
            if small:
                self.contact_evaluations_saved += 1
                return self._dQ + np.array(delta).reshape(2, 4)
        F, _ = self.correction.evaluate(z_start.tolist(), inputs[:4], inputs[4:], jacobian=False)
        return np.array(F).reshape(2, 4)

    def _contact_step(self, h: float):
        cfg = self._configuration(h)
        stepper = self._stepper(cfg)
        u = self._u
        inputs = u[_CURVATURE_W].tolist() + u[_ALIGNMENT_W].tolist()
        z_start = self.x[stepper.z_index]
        reusable = self._dQ_x is self.x and self._dQ_inputs is not None
        dQ_start = self._start_value(z_start, inputs)
        # the first guess from the last step's Jacobian when it belongs to this state, else from dQ[k]
        J_last = self._dQ_jacobian if reusable else None
        if stepper._predictor_source is not J_last:
            stepper.prime(J_last)
        # the linear prediction is not the state: the lever angles, pin forces and the divergence test come
        # after the correction
        self._advance_step(h)
        u_end = self._u
        end = inputs if u_end is u else u_end[_CURVATURE_W].tolist() + u_end[_ALIGNMENT_W].tolist()
        self._dQ_x = None  # until the step has completed
        self.x, self._dQ = stepper.complete(self.x, z_start, dQ_start, self.correction, inputs[:4], inputs[4:],
                                            None, end[:4], end[4:])
        self._dQ_x, self._dQ_inputs, self._dQ_jacobian = self.x, end, stepper.last_jacobian
        self._finish_step(cfg)

    @property
    def xdot(self) -> np.ndarray:
        """State rates at the end of the last step, the contact correction included."""
        xd = VehicleSimulator.xdot.fget(self)
        if self.correction is None:
            return xd
        return xd + self._contact_input @ self._dQ.reshape(-1)

    def contact_quantities(self):
        """Contact forces, flange force and flag, wheel forces Y and Q of every wheelset at the current state
        (:class:`vehicle_fmu.contact.WheelsetContactForces`; the linear contact when ``contact`` is None)."""
        wc = self.wheelset_contact or getattr(self, "_linear_contact", None)
        if wc is None:  # built once: the vehicle FMU asks at every recorded row (issue 12, co-simulation)
            wc = self._linear_contact = linear_contact(self.params, self.conicity)
        curvature, alignment = self._wheelset_inputs()
        n = N_DOF
        x = self.x
        return wc.forces(x[0:8:2] - alignment, x[1:8:2], x[n:n + 8:2], x[n + 1:n + 8:2], self.speed, curvature)

    def wheel_forces(self):
        """The lateral force Y [N] of each wheelset's flanging wheel on its rail (the larger outward one:
        ``max(Y_left, Y_right)`` of :meth:`contact_quantities`) and the vertical wheel force Q [N].

        With the linear contact in closed form (the vehicle FMU asks at every recorded row): conical wheels,
        linear creep and no flange give Y_left, Y_right = -+ F_y + Q lambda with F_y = -f22 xi_y, so
        Y = f22 |xi_y| + Q lambda, xi_y = y'/v - psi (:class:`vehicle_fmu.contact.WheelsetContact`).
        """
        if self.wheelset_contact is None:
            x, n = self.x, N_DOF
            Q = self._static_wheel_load
            if Q is None:
                Q = self._static_wheel_load = static_wheel_load(self.params)
            xi_y = x[n:n + 8:2] / self.speed - x[1:8:2]
            return self.params.f22 * np.abs(xi_y) + Q * self.conicity, Q
        f = self.contact_quantities()
        return np.maximum(f.Y_left, f.Y_right), f.Q

    def get_state(self) -> dict:
        state = super().get_state()
        state["contact_dQ"] = self._dQ.copy()
        # what makes the next step reuse dQ and make its first guess as the uninterrupted run would (a
        # restored run repeats it bit for bit): the inputs and the Jacobian of the end value
        reusable = self._dQ_x is self.x and self._dQ_inputs is not None
        state["contact_dQ_inputs"] = np.array(self._dQ_inputs) if reusable else None
        state["contact_dQ_jacobian"] = np.array(self._dQ_jacobian) if reusable else None
        return state

    def set_state(self, state: dict):
        super().set_state(state)
        self._dQ = np.array(state.get("contact_dQ", np.zeros((2, 4))), dtype=float)
        inputs, jacobian = state.get("contact_dQ_inputs"), state.get("contact_dQ_jacobian")
        if inputs is not None and jacobian is not None:
            self._dQ_x, self._dQ_inputs = self.x, np.asarray(inputs, float).tolist()
            self._dQ_jacobian = np.asarray(jacobian, float).tolist()
        else:
            self._dQ_x = self._dQ_inputs = self._dQ_jacobian = None


__all__ = ["ContactCorrection", "ImplicitContactStepper", "NonlinearVehicleIntegrator", "NonlinearVehicleSimulator",
           "NEWTON_TOLERANCE", "RELINEARISE_TOLERANCE"]
