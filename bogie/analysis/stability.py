"""Linear stability: eigenvalues versus speed, critical speed, instability class.

Li, thesis, Ch. 4: the vehicle is stable when every eigenvalue of the state
matrix has a negative real part (Eq. 4-3 to 4-5). The critical speed is the
lowest speed at which an eigenvalue crosses into the right half plane; it is
bracketed on a coarse speed grid and refined by bisection.

Instability classes (Li, thesis, Sec. 4.3):

- ``low-speed``: unstable from rest (the kinematic, v -> 0 limit is unstable);
- ``dynamic-low-conicity``: a dynamic instability confined to one bogie;
- ``conventional``: both bogies unstable (the critical mode spans both bogies,
  or the other bogie's mode follows within ``both_bogies_margin`` of the speed).

Each result also says whether the critical mode is ``divergent`` (real) or
``oscillatory`` and which bogie (``leading``, ``trailing``, ``both``) it lives in.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from bogie.units import KMH, to_kmh_rounded
from bogie_core.errors import ParameterError
from vehicle_fmu.assembly import build_vehicle
from vehicle_fmu.parameters import effective_stiffnesses, lever_lengths, with_values
from vehicle_fmu.state_space import state_matrices
from vehicle_fmu.topology import DOF_NAMES, N_DOF, vehicle_topology

STABILITY_TOLERANCE = 1e-9  # [1/s] real parts above this count as unstable
_LEADING = [i for i, n in enumerate(DOF_NAMES) if n.endswith(("w1", "w2", "TL"))]
_TRAILING = [i for i, n in enumerate(DOF_NAMES) if n.endswith(("w3", "w4", "TR"))]


def eigenvalues_vs_speed(model, conicity: float, speeds) -> np.ndarray:
    """Eigenvalues [1/s] of the state matrix at each speed, shape (n_speeds, 34).

    Parameters
    ----------
    model : VehicleModel
    conicity : float
        Equivalent conicity [-].
    speeds : array_like
        Speeds [m/s], > 0.
    """
    return np.linalg.eigvals(state_matrices(model, np.asarray(speeds, dtype=float), conicity))


def max_real_part(model, conicity, speeds) -> np.ndarray:
    """Largest eigenvalue real part [1/s] at each speed [m/s]."""
    return eigenvalues_vs_speed(model, conicity, speeds).real.max(axis=1)


def _mode_scale(model):
    # yaw and roll coordinates expressed as displacements at the wheelset half-base
    return np.array([model.params.a if not n.startswith("y") else 1.0 for n in DOF_NAMES])


@dataclass(frozen=True)
class CriticalMode:
    """The mode that goes unstable first.

    Attributes
    ----------
    eigenvalue_real, frequency_hz : float
        Real part [1/s] and frequency [Hz] just above the critical speed.
    nature : str
        ``divergent`` or ``oscillatory``.
    bogie : str
        ``leading``, ``trailing`` or ``both``.
    leading_share : float
        Share of the mode's amplitude in the leading bogie (wheelsets 1, 2 and frame) [-].
    """

    eigenvalue_real: float
    frequency_hz: float
    nature: str
    bogie: str
    leading_share: float


def _classify_mode(model, A, vec_tol=1e-3):
    w, V = np.linalg.eig(A)
    i = int(np.argmax(w.real))
    lam = w[i]
    x = np.abs(V[:N_DOF, i]) * _mode_scale(model)
    eL, eT = np.sum(x[_LEADING] ** 2), np.sum(x[_TRAILING] ** 2)
    share = float(eL / (eL + eT)) if eL + eT > 0 else 0.5
    bogie = "leading" if share > 0.8 else ("trailing" if share < 0.2 else "both")
    nature = "divergent" if abs(lam.imag) <= vec_tol * max(abs(lam.real), 1e-12) or lam.imag == 0 else "oscillatory"
    return CriticalMode(float(lam.real), float(abs(lam.imag) / (2 * np.pi)), nature, bogie, share), w, V


def _unstable_bogies(model, A):
    """Set of bogies that carry an unstable mode in state matrix A."""
    w, V = np.linalg.eig(A)
    scale = _mode_scale(model)
    found = set()
    for i in np.nonzero(w.real > STABILITY_TOLERANCE)[0]:
        x = np.abs(V[:N_DOF, i]) * scale
        eL, eT = np.sum(x[_LEADING] ** 2), np.sum(x[_TRAILING] ** 2)
        share = eL / (eL + eT)
        if share > 0.2:
            found.add("leading")
        if share < 0.8:
            found.add("trailing")
    return found


@dataclass(frozen=True)
class CriticalSpeedResult:
    """Critical speed at one conicity.

    Attributes
    ----------
    conicity : float
    critical_speed : float or None
        Lowest unstable speed [m/s]; None when stable up to ``vmax``; 0.0 when unstable from rest.
    instability : str or None
        ``low-speed``, ``dynamic-low-conicity``, ``conventional`` or None.
    mode : CriticalMode or None
    vmax : float
        Upper end of the scan [m/s].
    evaluations : int
        Number of eigenvalue problems solved.
    """

    conicity: float
    critical_speed: float | None
    instability: str | None
    mode: CriticalMode | None
    vmax: float
    evaluations: int

    def to_dict(self):
        """The report form (CLI JSON): speeds in km/h, ``critical_speed_kmh`` rounded to 0.001 km/h."""
        return {"conicity": self.conicity, "critical_speed_kmh": to_kmh_rounded(self.critical_speed),
                "instability": self.instability, "mode": None if self.mode is None else asdict(self.mode),
                "vmax_kmh": to_kmh_rounded(self.vmax, 6), "evaluations": self.evaluations}


def critical_speed(model, conicity: float, vmax: float = 540.0 * KMH, scan_step: float = 10.0 * KMH,
                   tolerance: float = 0.1 * KMH, vmin: float = 0.1 * KMH, classify: bool = True,
                   both_bogies_margin: float = 0.1) -> CriticalSpeedResult:
    """Lowest speed at which the vehicle is unstable.

    Brackets the first stable-to-unstable change on a grid vmin, scan_step,
    2*scan_step, ... vmax (all eigenvalue problems of the grid solved in one
    batched call) and bisects it to ``tolerance``.

    Parameters
    ----------
    model : VehicleModel
    conicity : float
        Equivalent conicity [-], > 0.
    vmax : float
        Upper end of the scan [m/s] (default 150 m/s = 540 km/h).
    scan_step : float
        Bracketing grid step [m/s] (default 10 km/h). An unstable window narrower than this can be missed.
    tolerance : float
        Bisection tolerance [m/s] (default 0.1 km/h).
    vmin : float
        Lowest speed tested [m/s] (default 0.1 km/h); unstable there means "unstable from rest".
    classify : bool
        Also classify the instability (one extra eigen-decomposition).
    both_bogies_margin : float
        Relative speed margin within which the other bogie must follow for the
        instability to count as both-bogie (conventional) [-].
    """
    problems = []
    if not (np.isfinite(conicity) and conicity > 0):
        problems.append(f"conicity must be > 0, got {conicity!r}")
    if not (np.isfinite(vmax) and vmax > vmin):
        problems.append(f"vmax must be > {vmin:g} m/s ({vmin / KMH:g} km/h), got {vmax!r} m/s")
    if not scan_step > 0 or not tolerance > 0:
        problems.append("the scan step and the tolerance must be > 0")
    if problems:
        raise ParameterError(problems)
    n = int(np.floor((vmax - vmin) / scan_step))
    grid = vmin + scan_step * np.arange(n + 1)
    if grid[-1] < vmax:
        grid = np.append(grid, vmax)
    rmax = max_real_part(model, conicity, grid)
    evaluations = len(grid)
    unstable = np.nonzero(rmax > STABILITY_TOLERANCE)[0]
    if len(unstable) == 0:
        return CriticalSpeedResult(float(conicity), None, None, None, float(vmax), evaluations)
    k = int(unstable[0])
    if k == 0:
        vc = 0.0
        v_probe = vmin
    else:
        lo, hi = grid[k - 1], grid[k]
        while hi - lo > tolerance:
            mid = 0.5 * (lo + hi)
            evaluations += 1
            if max_real_part(model, conicity, [mid])[0] > STABILITY_TOLERANCE:
                hi = mid
            else:
                lo = mid
        vc = 0.5 * (lo + hi)
        v_probe = hi
    mode = None
    instability = None
    if classify:
        A = state_matrices(model, [v_probe], conicity)[0]
        mode, _, _ = _classify_mode(model, A)
        evaluations += 1
        if vc == 0.0:
            instability = "low-speed"
        else:
            bogies = {mode.bogie} if mode.bogie != "both" else {"leading", "trailing"}
            if len(bogies) < 2:
                A2 = state_matrices(model, [min(vc * (1 + both_bogies_margin), vmax)], conicity)[0]
                bogies |= _unstable_bogies(model, A2)
                evaluations += 1
            instability = "conventional" if len(bogies) == 2 else "dynamic-low-conicity"
    return CriticalSpeedResult(float(conicity), float(vc), instability, mode, float(vmax), evaluations)


def critical_speed_table(model, conicities, **kwargs) -> list:
    """:func:`critical_speed` for each conicity, as a list of results."""
    return [critical_speed(model, float(c), **kwargs) for c in conicities]


def root_locus(model, conicity: float, speeds) -> dict:
    """Eigenvalues versus speed for a root-locus plot.

    Parameters
    ----------
    speeds : array_like
        Speeds [m/s], > 0.

    Returns
    -------
    dict
        ``speeds`` (n,) [m/s], ``real`` [1/s] and ``frequency_hz`` (n, 34), each row sorted by frequency.
    """
    ev = eigenvalues_vs_speed(model, conicity, speeds)
    order = np.argsort(np.abs(ev.imag), axis=1, kind="stable")
    ev = np.take_along_axis(ev, order, axis=1)
    return {"speeds": np.asarray(speeds, float), "real": ev.real, "frequency_hz": np.abs(ev.imag) / (2 * np.pi)}


# --------------------------------------------------------------------------------------------
# analytic minimum conicities (Li, thesis, Sec. 4.4.2)

def minimum_conicities(params) -> dict:
    """Analytic minimum conicities of the bogie sub-systems (Li, thesis, Sec. 4.4.2).

    Model I: xi by Eq. (4-15b) (3-DOF sub-system, divergent) and zeta_bar by
    Eq. (4-20b) (4-DOF sub-system, oscillatory). Model II: xi by Eq. (4-24b)
    and zeta_bar by Eq. (4-27) evaluated with the stiffness coefficients k1..k6
    of Eq. (3-6b). Eq. (4-27) as printed does not reproduce the thesis's own
    Model II values (0.022 / 0.0045); it is reported as computed, flagged
    ``"suspect"``.

    Returns
    -------
    dict
        ``xi``, ``zeta_bar`` [-] and the equations used; empty for vehicle
        types without levers.
    """
    ke = effective_stiffnesses(params)
    if not ke:
        return {}
    a0, r0, a, l0, b = params.a0, params.r0, params.a, params.l0, params.b
    f11, f22 = params.f11, params.f22
    l1, l2, l3, l4 = lever_lengths(params)
    c = r0 * f22 / (a0 * f11)
    if params.vehicle_type == "model-1":
        ke1, ke2 = ke["ke1"], ke["ke2"]
        g = b ** 2 * l2 ** 2 * l0
        xi = c * g / (a ** 2 * f22 * (1 / ke1 + 1 / ke2) + g)
        k_e = 2.0 / (1 / ke1 + 1 / ke2)  # Eq. 4-20b assumes ke1 = ke2; the harmonic mean reduces to it
        zeta = c * g / (4 * a ** 2 * f22 / k_e + g + 2 * a0 ** 2 * (a ** 2 + l0 ** 2) * f11 / (l0 ** 2 * k_e))
        return {"xi": xi, "zeta_bar": zeta, "xi_equation": "Eq. (4-15b)", "zeta_bar_equation": "Eq. (4-20b)"}
    ke1, ke2, ke3 = ke["ke1"], ke["ke2"], ke["ke3"]
    g = b ** 2 * l0 * l2 ** 2
    xi = c * g * ke1 / (2 * a ** 2 * f22 + g * ke1)
    g1, g2, g3 = b * (l1 + l3), b * (l1 + l2 + l3), b * l2
    g4, g5, g6 = b * (l1 + l3), b * l1, b * l3
    g7, g8, g9 = b * l3, b * l2, b * (l2 + l3)
    k1 = g1 ** 2 * ke1 + g7 ** 2 * ke3
    k2 = g7 * g8 * ke3
    k3 = g1 * g2 * ke1 + g7 * g9 * ke3
    k5 = g4 * g5 * ke2 + g8 * g9 * ke3
    k6 = g2 ** 2 * ke1 + g5 ** 2 * ke2 + g9 ** 2 * ke3
    num = (k1 + k2) * (k3 - k5)
    zeta = c * num / (8 * a * f22 * k1 + num + 2 * a0 ** 2 * f11 * k6 / a)
    return {"xi": xi, "zeta_bar": zeta, "xi_equation": "Eq. (4-24b)",
            "zeta_bar_equation": "Eq. (4-27) (suspect: does not reproduce the thesis's printed values)"}


# --------------------------------------------------------------------------------------------
# two-parameter critical-speed maps (Li, thesis, Figs 4.8-4.17, 7.9, 7.11)

def _case_critical_speed(base_params, joint_b, values, conicity, kwargs, locked_form="levers"):
    values = dict(values)
    lam = float(values.pop("conicity", conicity))
    params = with_values(base_params, values)
    model = build_vehicle(params, joint_b, locked_form)
    return critical_speed(model, lam, classify=False, **kwargs).critical_speed


def _map_row(args):
    base_params, (joint_b, locked_form), x_name, xs, y_name, y, conicity, kwargs = args
    return [_case_critical_speed(base_params, joint_b, {x_name: x, y_name: y}, conicity, kwargs, locked_form)
            for x in xs]


@dataclass(frozen=True)
class CriticalSpeedMap:
    """Critical speed over a grid of two parameters.

    Attributes
    ----------
    x_name, y_name : str
    x, y : ndarray
        Grid values [SI unit of each parameter].
    critical_speed : ndarray (len(y), len(x))
        Critical speed [m/s]; NaN where stable up to the scan limit.
    conicity : float
    """

    x_name: str
    y_name: str
    x: np.ndarray
    y: np.ndarray
    critical_speed: np.ndarray
    conicity: float

    def to_dict(self):
        """The report form (CLI JSON): ``critical_speed_kmh`` [km/h, rounded to 0.001], None where stable."""
        return {"x_name": self.x_name, "y_name": self.y_name, "x": self.x.tolist(), "y": self.y.tolist(),
                "conicity": self.conicity,
                "critical_speed_kmh": [[None if np.isnan(e) else to_kmh_rounded(e) for e in row]
                                       for row in self.critical_speed]}


def critical_speed_map(base_params, x_name: str, x_values, y_name: str, y_values, conicity: float = 0.1,
                       joint_b: str = "free", executor=None, progress=None, locked_form: str = "levers",
                       **kwargs) -> CriticalSpeedMap:
    """Critical speed over a two-parameter grid.

    Parameters
    ----------
    base_params : VehicleParameters
    x_name, y_name : str
        A parameter, a derived parameter (:data:`vehicle_fmu.parameters.DERIVED_PARAMETERS`) or ``conicity``.
    x_values, y_values : array_like
        Grid values in the parameter's SI unit.
    conicity : float
        Conicity when it is not an axis [-].
    joint_b : {"free", "locked"}
    executor : concurrent.futures.Executor, optional
        Where the rows run (e.g. :func:`bogie.studies.executors.process_pool`); None: in this process.
    progress : callable, optional
        Called with the number of finished rows.
    locked_form : {"levers", "thesis"}
        Reading of the locked form when ``joint_b == "locked"`` (see :func:`vehicle_fmu.assembly.build_vehicle`).
    **kwargs
        Passed to :func:`critical_speed` (vmax, scan_step, tolerance [m/s]).
    """
    xs, ys = np.asarray(x_values, float), np.asarray(y_values, float)
    # refuse bad axes before any work: evaluate the four corners' parameter sets
    for x in (xs[0], xs[-1]):
        for y in (ys[0], ys[-1]):
            vals = {x_name: x, y_name: y}
            vals.pop("conicity", None)
            corner = with_values(base_params, vals)
            if joint_b == "locked" and locked_form != "levers":
                vehicle_topology(corner, locked_form)  # e.g. the thesis's Model I form needs k_bo = k_bi
    tasks = [(base_params, (joint_b, locked_form), x_name, xs, y_name, y, conicity, kwargs) for y in ys]
    rows = []
    for i, row in enumerate(map(_map_row, tasks) if executor is None else executor.map(_map_row, tasks)):
        rows.append(row)
        if progress:
            progress(i + 1)
    v = np.array([[np.nan if e is None else e for e in row] for row in rows], dtype=float)
    return CriticalSpeedMap(x_name, y_name, xs, ys, v, float(conicity))
