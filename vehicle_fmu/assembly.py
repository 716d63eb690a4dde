"""Assembly of the equations of motion M q'' + (G + C) q' + (N + E) q = Q.

Li, thesis, Eq. (2-17), (2-18): E = a^T [k] a, C = a^T [c] a, with the
compatibility matrix ``a`` derived from the named elements of
:mod:`vehicle_fmu.topology`; G(v) and N(lambda) from the linear-creep wheelset
equations, Eq. (2-13).

Massless levers: the lever angles theta are extra coordinates of ``a``. With
joint B free they carry no inertia and no damper, so they are condensed
exactly (static condensation) into E; with joint B locked theta is held, so
the lever is part of the bogie frame and its rods act as primary and
secondary yaw springs b^2 k_w, b^2 k_b (Li, thesis, Sec. 7.2). The thesis's
own reading of the locked form (one secondary yaw spring b^2 k_b a bogie) is
the ``locked_form="thesis"`` topology (:data:`vehicle_fmu.topology.LOCKED_FORMS`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bogie_core.errors import ModelError, ParameterError

from .parameters import validate_parameters
from .topology import (
    DOF_INDEX,
    LOCKED_FORMS,
    DOF_NAMES,
    N_DOF,
    WHEELSETS,
    LateralSpring,
    LeverRod,
    RotationalSpring,
    Topology,
    vehicle_topology,
)

JOINT_B_STATES = ("free", "locked")


def compatibility_matrix(topology: Topology, params) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Compatibility matrix and element stiffness/damping vectors.

    Parameters
    ----------
    topology : Topology
    params : VehicleParameters

    Returns
    -------
    a : ndarray, shape (m, 17 + n_levers)
        Row i: deformation of element i [m or rad] per unit coordinate.
    k : ndarray, shape (m,)
        Element stiffness [N/m or N*m/rad].
    c : ndarray, shape (m,)
        Element damping [N*s/m or N*m*s/rad].
    """
    n = N_DOF + len(topology.levers)
    lever_index = {lv.name: N_DOF + i for i, lv in enumerate(topology.levers)}
    pivot = {lv.name: lv.pivot_body for lv in topology.levers}
    bodies = topology.bodies
    rows, ks, cs = [], [], []
    for el in topology.elements:
        row = np.zeros(n)
        if isinstance(el, LateralSpring):
            for sign, mk in ((1.0, el.marker_i), (-1.0, el.marker_j)):
                if mk is None:
                    continue
                dofs = bodies[mk.body].dofs
                row[dofs["y"]] += sign
                row[dofs["psi"]] += sign * mk.x
                if "phi" in dofs:
                    row[dofs["phi"]] -= sign * mk.z
        elif isinstance(el, RotationalSpring):
            row[bodies[el.body_i].dofs[el.axis]] += 1.0
            if el.body_j is not None:
                row[bodies[el.body_j].dofs[el.axis]] -= 1.0
        elif isinstance(el, LeverRod):
            row[bodies[el.body].dofs["psi"]] += -el.offset
            row[bodies[pivot[el.lever]].dofs["psi"]] += el.offset
            row[lever_index[el.lever]] += -el.arm
        else:  # pragma: no cover - topology only makes the three kinds
            raise ModelError(f"element {el.name!r} of unknown kind {type(el).__name__}")
        rows.append(row)
        ks.append(getattr(params, el.stiffness) * getattr(el, "factor", 1.0))
        damping = getattr(el, "damping", None)
        cs.append(getattr(params, damping) if damping else 0.0)
    return np.array(rows), np.array(ks), np.array(cs)


def mass_matrix(params) -> np.ndarray:
    """Diagonal inertia matrix M [kg, kg*m^2] in the order of Eq. (2-27)."""
    diag = [params.m_w, params.I_wz] * 4
    diag += [params.m_T, params.I_Tz, params.I_Tx] * 2
    diag += [params.m_b, params.I_bz, params.I_bx]
    return np.diag(diag)


def creep_damping_per_speed(params) -> np.ndarray:
    """G(v)*v: the creep damping matrix times the speed [N, N*m^2].

    Li, thesis, Eq. (2-13a): 2 f22 on each wheelset lateral, 2 a0^2 f11 on each
    wheelset yaw. G(v) = result / v.
    """
    G0 = np.zeros((N_DOF, N_DOF))
    for i in range(4):
        G0[2 * i, 2 * i] = 2.0 * params.f22
        G0[2 * i + 1, 2 * i + 1] = 2.0 * params.a0 ** 2 * params.f11
    return G0


def creep_stiffness(params, conicity: float) -> np.ndarray:
    """Creep stiffness matrix N(lambda) [N/rad, N*m/m] (Li, thesis, Eq. 2-13a).

    Lateral row: -2 f22 psi_w; yaw row: 2 a0 f11 lambda / r0 * y_w.
    """
    N = np.zeros((N_DOF, N_DOF))
    for i in range(4):
        N[2 * i, 2 * i + 1] = -2.0 * params.f22
        N[2 * i + 1, 2 * i] = 2.0 * params.a0 * params.f11 * conicity / params.r0
    return N


def irregularity_input_matrix(params, conicity: float) -> np.ndarray:
    """Input matrix of the track irregularities, shape (17, 8).

    Columns: y_a1, z_c1, y_a2, z_c2, ..., y_a4, z_c4 (alignment [m] and
    cross-level [m] at each wheelset). Li, thesis, Eq. (2-13c): the wheelset
    yaw equation is forced by 2 a0 f11 lambda / r0 * y_a + f11 lambda * z_c.
    """
    B = np.zeros((N_DOF, 8))
    for i in range(4):
        B[2 * i + 1, 2 * i] = 2.0 * params.a0 * params.f11 * conicity / params.r0
        B[2 * i + 1, 2 * i + 1] = params.f11 * conicity
    return B


@dataclass(frozen=True)
class LinearRailSystem:
    """A generic linear rail system M q'' + (G0/v + C) q' + (N0 + lambda*N1 + E) q = Q.

    The stability analysis needs only these matrices, so small test systems
    (e.g. one wheelset on springs) are analysed with the same code as the vehicle.

    Attributes
    ----------
    M, C, E, G0 : ndarray (n, n)
        Inertia, viscous damping, elastic matrix, creep damping times speed.
    N0, N1 : ndarray (n, n)
        Creep stiffness: conicity-independent part and part per unit conicity.
    """

    M: np.ndarray
    C: np.ndarray
    E: np.ndarray
    G0: np.ndarray
    N0: np.ndarray
    N1: np.ndarray

    def N(self, conicity: float) -> np.ndarray:
        """Creep stiffness matrix at ``conicity`` [-]."""
        if not conicity > 0:
            raise ParameterError(f"conicity must be > 0, got {conicity!r}")
        return self.N0 + conicity * self.N1


@dataclass(frozen=True)
class VehicleModel:
    """The assembled linear vehicle, for one joint-B state.

    Attributes
    ----------
    params : VehicleParameters
    topology : Topology
    joint_b : str
        ``"free"`` (levers turn about joint A) or ``"locked"`` (levers fixed to
        the bogie frame at theta = 0). Irrelevant for vehicles without levers.
    a, k, c : ndarray
        Compatibility matrix over the 17 DOFs and lever angles, element
        stiffness and damping vectors.
    M : ndarray (17, 17)
        Inertia [kg, kg*m^2].
    E : ndarray (17, 17)
        Elastic matrix in the given joint-B state [N/m, N, N*m].
    C : ndarray (17, 17)
        Viscous damping matrix.
    G0 : ndarray (17, 17)
        Creep damping times speed; G(v) = G0 / v.
    lever_gain : ndarray (n_levers, 17)
        Lever angle per unit coordinate with joint B free, theta = lever_gain @ q
        [rad per m or rad] (zeros when locked).
    lever_moment : ndarray (n_levers, 17)
        With joint B locked at theta = 0: the moment the lever's rods exert
        about joint A per unit coordinate [N*m per m or rad]; the pin at joint B
        carries T = -lever_moment @ q / d.
    locked_form : str
        Reading of the locked form (:data:`vehicle_fmu.topology.LOCKED_FORMS`): ``"levers"``
        (explicit levers held; the default and what the FMU's joint B does) or ``"thesis"`` (the
        thesis's conventional vehicle: no levers, one k_spsi = b^2 k_b a bogie). Only meaningful when
        ``joint_b == "locked"``; a free model is always ``"levers"``.
    """

    params: object
    topology: Topology
    joint_b: str
    a: np.ndarray
    k: np.ndarray
    c: np.ndarray
    M: np.ndarray
    E: np.ndarray
    C: np.ndarray
    G0: np.ndarray
    E_ext: np.ndarray
    lever_gain: np.ndarray
    lever_moment: np.ndarray
    locked_form: str = "levers"

    @property
    def element_names(self) -> tuple:
        return tuple(el.name for el in self.topology.elements)

    @property
    def n_levers(self) -> int:
        return len(self.topology.levers)

    def G(self, speed: float) -> np.ndarray:
        """Creep damping matrix at ``speed`` [m/s] (Li, thesis, Eq. 2-13a)."""
        if not speed > 0:
            raise ParameterError(f"speed must be > 0 m/s, got {speed!r}")
        return self.G0 / speed

    def N(self, conicity: float) -> np.ndarray:
        """Creep stiffness matrix at ``conicity`` [-]."""
        if not conicity > 0:
            raise ParameterError(f"conicity must be > 0, got {conicity!r}")
        return creep_stiffness(self.params, conicity)

    def element_deformations(self, q: np.ndarray) -> np.ndarray:
        """Deformation of every element [m or rad] for coordinates q (17,) or (17, n).

        Lever angles follow from q (free) or are zero (locked).
        """
        q = np.asarray(q, dtype=float)
        theta = self.lever_gain @ q
        return self.a[:, :N_DOF] @ q + self.a[:, N_DOF:] @ theta

    def group_elastic_matrix(self, group: str) -> np.ndarray:
        """Elastic matrix of one element group (``primary``, ``secondary`` or ``linkage``) alone.

        Levers are condensed (joint B free) or held (locked) as in :attr:`E`.
        """
        groups = np.array([el.group == group for el in self.topology.elements])
        if not groups.any():
            return np.zeros_like(self.E)
        a = self.a[groups]
        E_ext = a.T @ (self.k[groups][:, None] * a)
        if self.n_levers and self.joint_b == "free":
            Ett = E_ext[N_DOF:, N_DOF:]
            Eqt = E_ext[:N_DOF, N_DOF:]
            return E_ext[:N_DOF, :N_DOF] - Eqt @ np.linalg.solve(Ett, Eqt.T)
        return E_ext[:N_DOF, :N_DOF]

    def element_row(self, name: str) -> np.ndarray:
        """Deformation of element ``name`` per unit coordinate, levers included (17,)."""
        i = self.element_names.index(name)
        return self.a[i, :N_DOF] + self.a[i, N_DOF:] @ self.lever_gain


def build_vehicle(params, joint_b: str = "free", locked_form: str = "levers") -> VehicleModel:
    """Assemble the vehicle model.

    Parameters
    ----------
    params : VehicleParameters
        Validated parameters (see :func:`vehicle_fmu.parameters.vehicle_parameters`).
    joint_b : {"free", "locked"}
        State of joint B of every lever (Li, thesis, Sec. 7.1.2, Fig. 7.1).
    locked_form : {"levers", "thesis"}
        Reading of the locked form (Sec. 7.2; see :data:`vehicle_fmu.topology.LOCKED_FORMS`):
        the explicit levers held at theta = 0 (default), or the thesis's conventional vehicle with
        k_ppsi = b^2 k_w per wheelset and one k_spsi = b^2 k_b = k_ppsi/alpha per bogie. Ignored
        when joint B is free.

    Returns
    -------
    VehicleModel

    Raises
    ------
    ParameterError
        Invalid parameters or joint-B state.
    ModelError
        A free lever has no stiffness to fix its angle.
    """
    problems = validate_parameters(params)
    if joint_b not in JOINT_B_STATES:
        problems.append(f"joint_b must be one of {', '.join(JOINT_B_STATES)}, got {joint_b!r}")
    if locked_form not in LOCKED_FORMS:
        problems.append(f"locked_form must be one of {', '.join(LOCKED_FORMS)}, got {locked_form!r}")
    if problems:
        raise ParameterError(problems)
    if joint_b == "free":
        locked_form = "levers"
    topology = vehicle_topology(params, locked_form)
    a, k, c = compatibility_matrix(topology, params)
    E_ext = a.T @ (k[:, None] * a)
    C_ext = a.T @ (c[:, None] * a)
    nL = len(topology.levers)
    Eqq = E_ext[:N_DOF, :N_DOF]
    Eqt = E_ext[:N_DOF, N_DOF:]
    Ett = E_ext[N_DOF:, N_DOF:]
    if nL and np.any(C_ext[N_DOF:, :] != 0):
        raise ModelError("a damper acts on a massless lever; the lever angle would be a first-order state")
    if nL and joint_b == "free":
        diag = np.diag(Ett)
        if np.any(diag <= 0):
            bad = [lv.name for lv, d in zip(topology.levers, diag) if d <= 0]
            raise ModelError(f"lever(s) {', '.join(bad)} have no stiffness with joint B free "
                             "(all rod stiffnesses zero)")
        gain = -np.linalg.solve(Ett, Eqt.T)
        E = Eqq + Eqt @ gain
    else:
        gain = np.zeros((nL, N_DOF))
        E = Eqq.copy()
    E = 0.5 * (E + E.T)
    moment = Eqt.T.copy()  # generalised lever force per unit q with theta = 0
    return VehicleModel(
        params=params, topology=topology, joint_b=joint_b, a=a, k=k, c=c,
        M=mass_matrix(params), E=E, C=C_ext[:N_DOF, :N_DOF].copy(),
        G0=creep_damping_per_speed(params), E_ext=E_ext, lever_gain=gain, lever_moment=moment,
        locked_form=locked_form,
    )


def locked_yaw_stiffnesses(params, locked_form: str = "levers") -> dict:
    """Yaw stiffnesses the steering linkages give in a locked form (Li, thesis, Sec. 7.2).

    Read off the linkage part of the elastic matrix of ``build_vehicle(params, "locked", locked_form)``,
    so they follow the one definition of the form (:mod:`vehicle_fmu.topology`). The preset's own
    k_ppsi, k_spsi (zero for Models I/II) act in parallel and are not included.

    Parameters
    ----------
    params : VehicleParameters
        A Model I or Model II parameter set.
    locked_form : {"levers", "thesis"}

    Returns
    -------
    dict
        ``k_ppsi_outboard``, ``k_ppsi_inboard`` (per wheelset of the leading bogie) and ``k_spsi``
        (bogie frame to carbody, per bogie) [N*m/rad]; ``alpha`` = k_ppsi_outboard / k_spsi [-]
        (NaN when k_spsi = 0).
    """
    E = build_vehicle(params, "locked", locked_form).group_elastic_matrix("linkage")
    i = DOF_INDEX
    k_o, k_i, k_s = E[i["psi_w1"], i["psi_w1"]], E[i["psi_w2"], i["psi_w2"]], -E[i["psi_TL"], i["psi_b"]]
    return {"k_ppsi_outboard": float(k_o), "k_ppsi_inboard": float(k_i), "k_spsi": float(k_s),
            "alpha": float(k_o / k_s) if k_s else float("nan")}


def nullity(E: np.ndarray, rtol: float = 1e-9) -> int:
    """Degeneracy P of the elastic matrix (Li, thesis, Eq. 2-25): 17 - rank(E)."""
    s = np.linalg.svd(E, compute_uv=False)
    return int(np.sum(s <= rtol * s.max()))


def wheelset_index(i: int) -> tuple[int, int]:
    """Coordinate indices (y, psi) of wheelset ``i`` (1..4)."""
    return DOF_INDEX[f"y_w{i}"], DOF_INDEX[f"psi_w{i}"]


__all__ = [
    "JOINT_B_STATES", "LinearRailSystem", "VehicleModel", "build_vehicle", "compatibility_matrix", "mass_matrix",
    "creep_damping_per_speed", "creep_stiffness", "irregularity_input_matrix", "nullity", "wheelset_index",
    "locked_yaw_stiffnesses", "LOCKED_FORMS",
    "DOF_NAMES", "WHEELSETS",
]
