"""Nonlinear wheel-rail contact of one wheelset: geometry, flange, saturating creep, safety.

The thesis's model (Li, thesis, Eq. 2-13) is the small-amplitude limit of this one: conical wheels
(rolling-radius difference 2*lambda*y, no contact-angle difference), linear Kalker creep (f11, f22) and no
flange (Sec. 1.6: "the effects of flange contact are not taken into account"). Issue 12 adds, per wheelset:

- **contact geometry that stiffens with displacement** -- :class:`ParametricTread` (a documented
  parametric wheel profile) or :class:`TabulatedGeometry` (any tabulated contact-geometry function):
  rolling-radius difference Delta r(y), contact-angle difference and wheelset roll; its equivalent conicity
  against amplitude follows by harmonic balance (:func:`equivalent_conicity`);
- **flange contact**: beyond the flange clearance a stiff lateral spring (:class:`ContactParameters`);
- **saturating creep**: Shen-Hedrick-Elkins (:func:`shen_hedrick_elkins_factor`) on each wheel's resultant
  Kalker force, saturating to mu*Q;
- **safety quantities**: each wheel's lateral force Y and vertical force Q, the derailment quotient Y/Q and
  the Nadal limit (:func:`nadal_limit`).

Sign convention as :mod:`vehicle_fmu.topology`: y left, yaw anticlockwise seen from above. A wheelset
displaced by y > 0 moves the left wheel's contact point towards its flange. Forces are those of the rails on
the wheelset, as generalised forces on the wheelset's (y, psi) coordinates [N, N*m].

Everything is vectorised: each function accepts arrays of any shape (e.g. (4,) for the four wheelsets, or
(4, k) for k perturbed states at once) and broadcasts.
"""
from __future__ import annotations

import bisect
import dataclasses
import math
from dataclasses import dataclass, fields

import numpy as np

from bogie_core.errors import ParameterError
from vehicle_fmu.parameters import ParameterSpec

# ----------------------------------------------------------------------------------------- parameters

#: Source of each default of :class:`ContactParameters`.
CONTACT_PARAMETER_SOURCES = {
    "friction": "a common dry-rail wheel-rail friction coefficient in hunting studies (e.g. Polach, Wear 258 "
                "(2005) 992-1000 uses 0.3-0.4); a parameter, not a measured value",
    "flange_stiffness": "rail lateral stiffness of Cooperrider's flange model, 14.6 MN/m (N. K. Cooperrider, "
                        "ASME J. Eng. Industry 94 (1972) 752-762; used by True & Jensen, and in many hunting "
                        "studies since)",
    "flange_angle": "70 deg, the flange angle of the S1002 wheel profile (EN 13715) used in the Nadal limit",
    "conicity_rise": "chosen: the equivalent conicity at an amplitude equal to the flange clearance is twice its "
                     "small-amplitude value (slow rise on the tread, steeper towards the flange, the shape of "
                     "measured lambda_eq(A) curves; see O. Polach, Vehicle System Dynamics 48 suppl. 1 (2010) "
                     "19-36)",
    "tread_exponent": "chosen: cubic growth of the rolling radius towards the flange root (the contact angle and "
                      "rolling radius are smooth at the centre, so the small-amplitude model is the thesis's)",
    "contact_angle_term": "the lateral component of the wheel loads on the contact angles (the 'gravitational "
                          "stiffness' of the wheelset, e.g. A. H. Wickens, Fundamentals of Rail Vehicle "
                          "Dynamics, Swets & Zeitlinger, 2003)",
}


@dataclass(frozen=True)
class ContactParameters:
    """Parameters of the nonlinear contact that the vehicle parameters do not hold.

    Attributes
    ----------
    friction : float
        Wheel-rail friction coefficient mu [-], > 0 (creep saturation and the Nadal limit).
    flange_stiffness : float
        Lateral stiffness of the flange contact beyond the clearance [N/m], > 0.
    flange_angle : float
        Flange contact angle gamma [rad], in (0, pi/2).
    conicity_rise : float
        Equivalent conicity at an amplitude equal to the flange clearance over the small-amplitude conicity
        [-], >= 1 (1 = conical wheels up to the flange).
    tread_exponent : float
        Exponent n of the tread's rise towards the flange root [-], >= 2.
    contact_angle_term : bool
        Include the lateral force of the wheel loads on the contact-angle difference.

    Sources of the defaults: :data:`CONTACT_PARAMETER_SOURCES`.
    """

    friction: float = 0.3
    flange_stiffness: float = 14.6e6
    flange_angle: float = math.radians(70.0)
    conicity_rise: float = 2.0
    tread_exponent: float = 3.0
    contact_angle_term: bool = True

    def problems(self) -> list:
        """Every invalid value (empty when all are valid)."""
        out = []
        checks = (("friction", lambda v: v > 0, "> 0 [-]"),
                  ("flange_stiffness", lambda v: v > 0, "> 0 [N/m]"),
                  ("flange_angle", lambda v: 0 < v < math.pi / 2, "in (0, pi/2) [rad]"),
                  ("conicity_rise", lambda v: v >= 1, ">= 1 [-]"),
                  ("tread_exponent", lambda v: v >= 2, ">= 2 [-]"))
        for name, ok, text in checks:
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and ok(v)):
                out.append(f"contact parameter {name} must be {text}, got {v!r}")
        return out

    def replace(self, **changes) -> "ContactParameters":
        names = {f.name for f in fields(self)}
        unknown = sorted(set(changes) - names)
        if unknown:
            raise ParameterError([f"unknown contact parameter {n!r} (known: {', '.join(sorted(names))})"
                                  for n in unknown])
        return dataclasses.replace(self, **changes)


#: The one specification of the contact parameters (name -> unit, description, constraint, default, source),
#: in the form of the vehicle parameters' :data:`vehicle_fmu.parameters.PARAMETER_SPECS`. The flange
#: clearance is a vehicle parameter (``flange_clearance``), not repeated here. ``--set NAME=VALUE`` on the
#: analyses' command line addresses these names as it addresses the vehicle parameters (SI units; the
#: boolean ``contact_angle_term`` as 1 or 0).
CONTACT_PARAMETER_SPECS: dict = {
    s.name: s for s in (
        ParameterSpec("friction", "1", "wheel-rail friction coefficient mu (creep saturation, Nadal limit)",
                      "positive", ContactParameters.friction, CONTACT_PARAMETER_SOURCES["friction"]),
        ParameterSpec("flange_stiffness", "N/m", "lateral stiffness of the flange contact beyond the clearance",
                      "positive", ContactParameters.flange_stiffness, CONTACT_PARAMETER_SOURCES["flange_stiffness"]),
        ParameterSpec("flange_angle", "rad", "flange contact angle gamma, in (0, pi/2)", "angle",
                      ContactParameters.flange_angle, CONTACT_PARAMETER_SOURCES["flange_angle"]),
        ParameterSpec("conicity_rise", "1", "tread: equivalent conicity at the flange clearance over the "
                      "small-amplitude conicity, >= 1", "at-least-1", ContactParameters.conicity_rise,
                      CONTACT_PARAMETER_SOURCES["conicity_rise"]),
        ParameterSpec("tread_exponent", "1", "tread: exponent n of the rolling radius's rise towards the flange "
                      "root, >= 2", "at-least-2", ContactParameters.tread_exponent,
                      CONTACT_PARAMETER_SOURCES["tread_exponent"]),
        ParameterSpec("contact_angle_term", "1", "1 = include the lateral force of the wheel loads on the "
                      "contact-angle difference, 0 = leave it out", "bool", 1.0,
                      CONTACT_PARAMETER_SOURCES["contact_angle_term"]),
    )
}


def contact_parameters(overrides=None) -> ContactParameters:
    """Contact parameters from the defaults of :data:`CONTACT_PARAMETER_SPECS` and ``overrides``.

    Parameters
    ----------
    overrides : mapping, optional
        name -> value [SI unit of :data:`CONTACT_PARAMETER_SPECS`]; ``contact_angle_term`` 1 or 0.

    Raises
    ------
    ParameterError
        With every problem at once: unknown names (with a hint) and invalid values, each naming the parameter.
    """
    from vehicle_fmu.parameters import did_you_mean

    problems, values = [], {}
    for name, value in (overrides or {}).items():
        if name not in CONTACT_PARAMETER_SPECS:
            problems.append(f"unknown contact parameter {name!r}{did_you_mean(name, CONTACT_PARAMETER_SPECS)}; "
                            f"known: {', '.join(CONTACT_PARAMETER_SPECS)}")
            continue
        if name == "contact_angle_term":
            if isinstance(value, bool) or value in (0, 1):
                values[name] = bool(value)
            else:
                problems.append(f"contact parameter contact_angle_term must be 1 or 0, got {value!r}")
            continue
        values[name] = value
    if problems:
        candidate = ContactParameters()
        good = {k: v for k, v in values.items() if k != "contact_angle_term"}
        problems += dataclasses.replace(candidate, **good).problems() if good else []
        raise ParameterError(problems)
    contact = dataclasses.replace(ContactParameters(), **values)
    invalid = contact.problems()
    if invalid:
        raise ParameterError(invalid)
    return contact


def static_wheel_load(params) -> float:
    """Static vertical load of one wheel [N]: the vehicle's weight shared by its eight wheels.

    Q = (m_b + 2 m_T + 4 m_w) g / 8 (Li, thesis, Table 2.2 masses; the wheelset's own weight included).
    """
    return (params.m_b + 2.0 * params.m_T + 4.0 * params.m_w) * params.g / 8.0


def flange_forces(lateral_displacements, clearance: float, stiffness: float) -> tuple:
    """Flange force magnitudes and contact flags of wheelsets, F = k_f max(|y| - y_f, 0) (the flange law of
    :class:`WheelsetContact`), on plain floats (the vehicle FMU evaluates it every step).

    Parameters
    ----------
    lateral_displacements : iterable of float
        Wheelset lateral displacements from the track centre line y [m].
    clearance : float
        Flange clearance y_f [m].
    stiffness : float
        Flange stiffness k_f [N/m] (0: no flange, e.g. the linear contact; the flags still mark |y| > y_f).

    Returns
    -------
    (list of float, list of int)
        Flange forces [N] and flags (1 beyond the clearance, else 0).
    """
    over = [abs(y) - clearance for y in lateral_displacements]
    return [stiffness * d if d > 0.0 else 0.0 for d in over], [1 if d > 0.0 else 0 for d in over]


def nadal_limit(flange_angle: float, friction: float) -> float:
    """Nadal's limit of the derailment quotient Y/Q [-].

    Y/Q = (tan gamma - mu) / (1 + mu tan gamma) (M. J. Nadal, 1896: the limit of flange climbing behind the
    derailment criteria of e.g. EN 14363).

    Parameters
    ----------
    flange_angle : float
        gamma [rad].
    friction : float
        Flange friction coefficient mu [-].
    """
    t = math.tan(flange_angle)
    return (t - friction) / (1.0 + friction * t)


# ----------------------------------------------------------------------------------------- geometry

class ContactGeometry:
    """A wheelset's contact geometry against its lateral displacement y [m] from the track centre.

    Subclasses give :meth:`rolling_radius_difference` Delta r(y) = r_left - r_right [m] and
    :meth:`contact_angle_difference` tan(delta_left) - tan(delta_right) [-]. ``conicity`` is the
    small-amplitude value d(Delta r)/dy / 2 at y = 0 (the linear model's lambda).
    """

    conicity: float
    half_gauge: float

    def rolling_radius_difference(self, y):  # pragma: no cover - abstract
        raise NotImplementedError

    def contact_angle_difference(self, y):  # pragma: no cover - abstract
        raise NotImplementedError

    def contact_angle_tangents(self, y):
        """(tan delta_left, tan delta_right) [-]; by default split evenly about the conicity."""
        d = 0.5 * self.contact_angle_difference(y)
        return self.conicity + d, self.conicity - d

    def wheelset_roll(self, y):
        """Roll angle of the wheelset on level rails, Delta r(y) / (2 a0) [rad]."""
        return self.rolling_radius_difference(y) / (2.0 * self.half_gauge)

    def angle_tangents(self, y: float) -> tuple:
        """:meth:`contact_angle_tangents` at one displacement y [m], as floats (this default evaluates the
        vectorised method; the geometries of this module override it with their closed forms)."""
        tan_l, tan_r = self.contact_angle_tangents(np.array([float(y)]))
        return float(tan_l[0]), float(tan_r[0])

    def terms(self, y: float) -> tuple:
        """(Delta r, d(Delta r)/dy, tan d_L - tan d_R, d(tan d_L - tan d_R)/dy) at one displacement y [m]
        [m, -, -, 1/m], as floats: what the time integrator's contact kernel
        (:meth:`WheelsetContact.correction_terms`) needs per wheelset and step.

        This default evaluates the vectorised methods and takes the slopes by central differences (step
        1e-7 m); the geometries of this module override it with their closed forms.
        """
        e = 1e-7
        ys = np.array([y, y - e, y + e])
        dr = self.rolling_radius_difference(ys)
        dt = self.contact_angle_difference(ys)
        return float(dr[0]), float(dr[2] - dr[1]) / (2 * e), float(dt[0]), float(dt[2] - dt[1]) / (2 * e)


@dataclass(frozen=True)
class ParametricTread(ContactGeometry):
    """Wheel tread whose rolling radius rises faster towards the flange (documented parametric form).

    The rolling radius of a wheel grows with the shift s of its contact point towards its flange [m] as::

        rho(s) = lambda s + c max(s, 0)^n                         for s <= y_f
        rho(s) = rho(y_f) + rho'(y_f) (s - y_f)                   for s > y_f  (continued on the flange root)

    so that a wheelset displaced by y has r_left = r0 + rho(y), r_right = r0 + rho(-y) and::

        Delta r(y)      = rho(y) - rho(-y)     = 2 lambda y + c sign(y) |y|^n     (|y| <= y_f)
        tan d_L - tan d_R = rho'(y) - rho'(-y) = n c sign(y) |y|^(n-1)           (|y| <= y_f)

    With n >= 2 both are smooth at y = 0 with slopes 2 lambda and 0: the small-amplitude model is the
    thesis's conical wheelset (Li, thesis, Eq. 2-13) at conicity lambda. The coefficient c is set so that the
    equivalent conicity at an amplitude equal to the flange clearance is ``rise * lambda``::

        c = 2 (rise - 1) lambda / (W_n y_f^(n-1)),  W_n = (2/pi) int_0^pi sin^(n+1)(t) dt

    (harmonic balance of c sign(y)|y|^n, see :func:`equivalent_conicity`; W_3 = 3/4).

    Attributes
    ----------
    conicity : float
        Small-amplitude conicity lambda [-], > 0.
    flange_clearance : float
        y_f [m], > 0.
    half_gauge : float
        a0 [m].
    rise : float
        lambda_eq(y_f) / lambda [-], >= 1.
    exponent : float
        n [-], >= 2.
    """

    conicity: float
    flange_clearance: float
    half_gauge: float
    rise: float = 2.0
    exponent: float = 3.0

    def __post_init__(self):
        problems = []
        for name, ok in (("conicity", self.conicity > 0), ("flange_clearance", self.flange_clearance > 0),
                         ("half_gauge", self.half_gauge > 0), ("rise", self.rise >= 1),
                         ("exponent", self.exponent >= 2)):
            if not (math.isfinite(getattr(self, name)) and ok):
                problems.append(f"tread {name} is invalid: {getattr(self, name)!r}")
        if problems:
            raise ParameterError(problems)
        n = self.exponent
        c = 2.0 * (self.rise - 1.0) * self.conicity / (_wallis(n) * self.flange_clearance ** (n - 1.0))
        object.__setattr__(self, "_c", c)
        object.__setattr__(self, "_root", self.conicity + n * c * self.flange_clearance ** (n - 1.0))

    @property
    def coefficient(self) -> float:
        """c [m^(1-n)]."""
        return self._c

    @property
    def root_slope(self) -> float:
        """tan of the contact angle at the flange root, rho'(y_f) [-]."""
        return self._root

    def rolling_radius_increase(self, s):
        """rho(s) [m] for contact-point shifts s towards the flange [m]."""
        s = np.asarray(s, dtype=float)
        lam, yf = self.conicity, self.flange_clearance
        sp = np.clip(s, 0.0, yf)
        return lam * s + self._c * sp ** self.exponent + (self._root - lam) * np.maximum(s - yf, 0.0)

    def contact_angle_tangent(self, s):
        """tan of the contact angle, rho'(s) [-]."""
        s = np.asarray(s, dtype=float)
        sp = np.clip(s, 0.0, self.flange_clearance)
        return self.conicity + self.exponent * self._c * sp ** (self.exponent - 1.0)

    def rolling_radius_difference(self, y):
        """rho(y) - rho(-y) [m], in closed form (one branch per side)."""
        y = np.asarray(y, dtype=float)
        a = np.abs(y)
        ac = np.minimum(a, self.flange_clearance)
        return np.sign(y) * (2.0 * self.conicity * a + self._c * ac ** self.exponent
                             + (self._root - self.conicity) * (a - ac))

    def contact_angle_tangents(self, y):
        y = np.asarray(y, dtype=float)
        return self.contact_angle_tangent(y), self.contact_angle_tangent(-y)

    def contact_angle_difference(self, y):
        """rho'(y) - rho'(-y) [-], in closed form."""
        y = np.asarray(y, dtype=float)
        ac = np.minimum(np.abs(y), self.flange_clearance)
        return np.sign(y) * (self.exponent * self._c) * ac ** (self.exponent - 1.0)

    def angle_tangents(self, y: float) -> tuple:
        """(rho'(y), rho'(-y)) at one displacement y [m]: only the wheel whose contact point shifts towards
        its flange leaves the conicity lambda."""
        lam, yf, n = self.conicity, self.flange_clearance, self.exponent
        a = abs(y)
        rise = n * self._c * (a if a < yf else yf) ** (n - 1.0)
        return (lam + rise, lam) if y > 0.0 else (lam, lam + rise) if y < 0.0 else (lam, lam)

    def terms(self, y: float) -> tuple:
        """:meth:`ContactGeometry.terms` in closed form (one branch per side)::

            d(Delta r)/dy = 2 lambda + n c min(|y|, y_f)^(n-1)
            d(tan d_L - tan d_R)/dy = n (n-1) c |y|^(n-2) for |y| < y_f, 0 beyond (the flange root's cone)
        """
        lam, yf, n, c = self.conicity, self.flange_clearance, self.exponent, self._c
        a = abs(y)
        on_tread = a < yf
        ac = a if on_tread else yf
        p2 = ac ** (n - 2.0)        # ac^(n-2) (1 for n = 2)
        p1 = p2 * ac                # ac^(n-1)
        s = -1.0 if y < 0.0 else 1.0
        return (s * (2.0 * lam * a + c * p1 * ac + (self._root - lam) * (a - ac)), 2.0 * lam + n * c * p1,
                s * n * c * p1, n * (n - 1.0) * c * p2 if on_tread else 0.0)


@dataclass(frozen=True)
class LinearGeometry(ContactGeometry):
    """The thesis's conical wheelset: Delta r = 2 lambda y, equal contact angles (Li, thesis, Eq. 2-13)."""

    conicity: float
    half_gauge: float

    def rolling_radius_difference(self, y):
        return 2.0 * self.conicity * np.asarray(y, dtype=float)

    def contact_angle_difference(self, y):
        return np.zeros_like(np.asarray(y, dtype=float))

    def terms(self, y: float) -> tuple:
        return 2.0 * self.conicity * y, 2.0 * self.conicity, 0.0, 0.0

    def angle_tangents(self, y: float) -> tuple:
        return self.conicity, self.conicity


@dataclass(frozen=True)
class TabulatedGeometry(ContactGeometry):
    """A tabulated contact-geometry function (e.g. from wheel and rail profiles), linearly interpolated.

    Attributes
    ----------
    y : ndarray
        Lateral displacements [m], strictly increasing, spanning 0.
    delta_r : ndarray
        Rolling-radius difference r_left - r_right at ``y`` [m] (odd in y for symmetric profiles).
    delta_tan : ndarray
        tan(delta_left) - tan(delta_right) at ``y`` [-].
    half_gauge : float
        a0 [m].

    Outside the table the end slopes are continued.
    """

    y: np.ndarray
    delta_r: np.ndarray
    delta_tan: np.ndarray
    half_gauge: float

    def __post_init__(self):
        y = np.asarray(self.y, float)
        problems = []
        if y.ndim != 1 or len(y) < 3 or np.any(np.diff(y) <= 0):
            problems.append("table y must be strictly increasing with at least 3 points")
        elif not y[0] < 0 < y[-1]:
            problems.append("table y must span y = 0")
        for name in ("delta_r", "delta_tan"):
            if np.shape(getattr(self, name)) != np.shape(y):
                problems.append(f"table {name} must have the shape of y {np.shape(y)}")
        if problems:
            raise ParameterError(problems)
        # the table as floats with each segment's slopes, for the scalar path (terms); the end slopes
        # continue beyond the table
        tv = [np.asarray(t, float) for t in (self.delta_r, self.delta_tan)]
        slopes = [np.diff(t) / np.diff(y) for t in tv]
        object.__setattr__(self, "_scalar_table", (y.tolist(), tv[0].tolist(), tv[1].tolist(),
                                                   slopes[0].tolist(), slopes[1].tolist()))
        object.__setattr__(self, "_conicity", 0.5 * float(np.interp(1e-9, self.y, self.delta_r)
                                                          - np.interp(-1e-9, self.y, self.delta_r)) / 2e-9)

    @property
    def conicity(self) -> float:
        """Half the slope of Delta r at y = 0 [-]."""
        return self._conicity

    def _interp(self, table, y):
        y = np.asarray(y, float)
        ty, tv = np.asarray(self.y, float), np.asarray(table, float)
        out = np.interp(y, ty, tv)
        lo = (tv[1] - tv[0]) / (ty[1] - ty[0])
        hi = (tv[-1] - tv[-2]) / (ty[-1] - ty[-2])
        return out + np.where(y < ty[0], lo * (y - ty[0]), 0.0) + np.where(y > ty[-1], hi * (y - ty[-1]), 0.0)

    def rolling_radius_difference(self, y):
        return self._interp(self.delta_r, y)

    def contact_angle_difference(self, y):
        return self._interp(self.delta_tan, y)

    def angle_tangents(self, y: float) -> tuple:
        d = 0.5 * self.terms(y)[2]
        return self._conicity + d, self._conicity - d

    def terms(self, y: float) -> tuple:
        """:meth:`ContactGeometry.terms` from the table: the values interpolated linearly, the slopes those
        of the segment holding y (the end segments' beyond the table; at a knot, the segment above it)."""
        ty, dr, dt, sr, st = self._scalar_table
        j = min(max(bisect.bisect_right(ty, y) - 1, 0), len(ty) - 2)
        u = y - ty[j]
        return dr[j] + sr[j] * u, sr[j], dt[j] + st[j] * u, st[j]


def _wallis(n: float) -> float:
    """W_n = (2/pi) int_0^pi sin^(n+1)(t) dt = (2/sqrt(pi)) Gamma(n/2 + 1) / Gamma(n/2 + 3/2)."""
    return 2.0 / math.sqrt(math.pi) * math.exp(math.lgamma(n / 2.0 + 1.0) - math.lgamma(n / 2.0 + 1.5))


def equivalent_conicity(geometry: ContactGeometry, amplitudes, n_points: int = 256) -> np.ndarray:
    """Equivalent conicity against amplitude by harmonic balance (describing function) [-].

    For y = A sin(t) the fundamental of Delta r(y)/2 is lambda_eq(A) A sin(t) with::

        lambda_eq(A) = 1/(pi A) int_0^{2 pi} Delta r(A sin t)/2 sin t dt

    (the first-harmonic, describing-function definition; UIC 519 standardises the determination of the
    equivalent conicity by related linearisations). Integrated by the trapezoidal rule on ``n_points`` equally spaced phases
    (spectrally accurate for a periodic integrand).

    Parameters
    ----------
    geometry : ContactGeometry
    amplitudes : array_like
        Amplitudes A [m], > 0.

    Returns
    -------
    ndarray
        lambda_eq(A), same shape as ``amplitudes``.
    """
    A = np.asarray(amplitudes, dtype=float)
    if np.any(~(A > 0)):
        raise ParameterError("amplitudes must be > 0 m")
    t = 2.0 * np.pi * np.arange(n_points) / n_points
    s = np.sin(t)
    dr = geometry.rolling_radius_difference(A[..., None] * s)
    return (0.5 * dr * s).mean(axis=-1) * 2.0 / A


def pure_rolling_radius(geometry: ContactGeometry, params) -> float:
    """Smallest curve radius a wheelset negotiates in pure rolling within the flange clearance [m].

    R = a0 r0 / (Delta r(y_f) / 2) (Li, thesis, Eq. 3-9 with the displacement-dependent Delta r).
    """
    dr = float(geometry.rolling_radius_difference(params.flange_clearance))
    return params.a0 * params.r0 / (0.5 * dr)


# ----------------------------------------------------------------------------------------- creep

def shen_hedrick_elkins_factor(ratio):
    """Saturation factor of Shen, Hedrick and Elkins, F/F_lin [-], for beta = F_lin/(mu Q).

    F = mu Q (beta - beta^2/3 + beta^3/27) for beta < 3, F = mu Q for beta >= 3 (Z. Y. Shen, J. K. Hedrick,
    J. A. Elkins, "A comparison of alternative creep force models for rail vehicle dynamic analysis",
    Proc. 8th IAVSD Symposium, Swets & Zeitlinger, 1983, 591-605; the cubic of Johnson and Vermeulen).
    The factor is 1 at beta = 0 and the force's slope is continuous at beta = 3.

    Parameters
    ----------
    ratio : array_like
        beta >= 0 [-].
    """
    b = np.asarray(ratio, dtype=float)
    bb = np.minimum(b, 3.0)
    poly = 1.0 - bb / 3.0 + bb * bb / 27.0
    return np.where(b < 3.0, poly, 1.0 / np.maximum(b, 3.0))


def saturated_creep_forces(xi_x, xi_y, f11, f22, wheel_load, friction):
    """Longitudinal and lateral creep force of one wheel [N] (forces of the rail on the wheel).

    Kalker's linear forces -f11 xi_x, -f22 xi_y (J. J. Kalker, Three-dimensional elastic bodies in rolling
    contact, Kluwer, 1990; spin neglected as in Li, thesis, Eq. 2-11), scaled together by the
    Shen-Hedrick-Elkins factor of their resultant so the resultant never exceeds mu Q.

    Parameters
    ----------
    xi_x, xi_y : array_like
        Longitudinal and lateral creepage [-].
    f11, f22 : float
        Kalker coefficients of one wheel [N].
    wheel_load : float
        Normal load Q [N].
    friction : float
        mu [-].

    Returns
    -------
    Fx, Fy : ndarray [N]
    """
    fx = -f11 * np.asarray(xi_x, float)
    fy = -f22 * np.asarray(xi_y, float)
    eps = shen_hedrick_elkins_factor(np.hypot(fx, fy) / (friction * wheel_load))
    return eps * fx, eps * fy


# ----------------------------------------------------------------------------------------- the wheelset

@dataclass(frozen=True)
class WheelsetContactForces:
    """Contact forces of wheelsets at one state (arrays, one entry per wheelset).

    Attributes
    ----------
    lateral, yaw : ndarray
        Generalised force on the wheelset's y [N] and psi [N*m] (sum over both wheels).
    flange : ndarray
        Flange force magnitude [N] (>= 0; on the left wheel when y > 0).
    flange_contact : ndarray of bool
        |y| beyond the flange clearance.
    Y_left, Y_right : ndarray
        Lateral force of each wheel on its rail, positive towards the field side (outwards) [N].
    Q : float
        Vertical wheel force [N] (static; the model has no wheelset roll or load transfer).
    xi_x, xi_y : ndarray
        Creepages [-].
    saturation : ndarray
        Shen-Hedrick-Elkins factor F/F_lin of each wheel [-] (1 = linear).
    """

    lateral: np.ndarray
    yaw: np.ndarray
    flange: np.ndarray
    flange_contact: np.ndarray
    Y_left: np.ndarray
    Y_right: np.ndarray
    Q: float
    xi_x: np.ndarray
    xi_y: np.ndarray
    saturation: np.ndarray

    @property
    def derailment_quotient(self) -> np.ndarray:
        """max(Y_left, Y_right)/Q of each wheelset [-]."""
        return np.maximum(self.Y_left, self.Y_right) / self.Q


class WheelsetContact:
    """Contact forces of a wheelset from its displacement, yaw, their rates, speed and curvature.

    Creepages (Li, thesis, Eq. 2-11; equal in magnitude on both wheels, xi_x of opposite sign)::

        xi_x = Delta r(y)/(2 r0) + a0 psi'/v + a0 kappa,      xi_y = y'/v - psi

    Forces on the wheelset::

        F_y = 2 F_y,wheel(xi_x, xi_y) - Q (tan d_L - tan d_R) - F_flange(y)
        M_z = 2 a0 F_x,wheel(xi_x, xi_y)

    with (F_x, F_y)_wheel = eps (-f11 xi_x, -f22 xi_y) the saturated Kalker forces of one wheel
    (:func:`saturated_creep_forces`; both wheels carry the static load Q, so eps is the same on both) and
    the flange force
    F_flange = k_f sign(y) max(|y| - y_f, 0). With :class:`LinearGeometry`, unlimited friction and no flange
    these are the thesis's linear terms -2 f22 (y'/v - psi) and -2 a0 f11 (lambda y/r0 + a0 psi'/v + a0 kappa).

    Parameters
    ----------
    params : VehicleParameters
        a0, r0, f11, f22 (per wheel), flange_clearance and the masses (static wheel load).
    geometry : ContactGeometry
    contact : ContactParameters
    saturation : bool
        Saturating creep (Shen-Hedrick-Elkins) or linear Kalker creep.
    flange : bool
        Flange spring beyond the clearance.
    """

    def __init__(self, params, geometry: ContactGeometry, contact: ContactParameters | None = None,
                 saturation: bool = True, flange: bool = True):
        contact = contact or ContactParameters()
        problems = contact.problems()
        if problems:
            raise ParameterError(problems)
        self.params = params
        self.geometry = geometry
        self.contact = contact
        self.saturation = bool(saturation)
        self.flange = bool(flange)
        self.Q = static_wheel_load(params)
        self._angle_term = bool(contact.contact_angle_term) and not isinstance(geometry, LinearGeometry)
        # the constants of the scalar kernel (correction_terms), looked up once
        self._kernel_constants = (float(params.a0), float(params.r0), float(params.f11), float(params.f22),
                                  float(self.Q), 1.0 / (contact.friction * self.Q), float(contact.flange_stiffness),
                                  float(params.flange_clearance))

    def forces(self, y, psi, ydot, psidot, speed, curvature=0.0) -> WheelsetContactForces:
        """All contact quantities (see :class:`WheelsetContactForces`).

        Parameters
        ----------
        y : array_like
            Lateral displacement from the track centre line [m].
        psi : array_like
            Yaw relative to the track's radial direction [rad].
        ydot, psidot : array_like
            Their rates [m/s, rad/s].
        speed : float
            v [m/s], > 0.
        curvature : array_like
            Track curvature at the wheelset [1/m] (+ left-hand).
        """
        p, c = self.params, self.contact
        y = np.asarray(y, float)
        if y.ndim == 1 and y.size <= FEW_WHEELSETS:
            return self._forces_few(y, psi, ydot, psidot, speed, curvature)
        xi_x = (self.geometry.rolling_radius_difference(y) / (2.0 * p.r0) + p.a0 * np.asarray(psidot) / speed
                + p.a0 * np.asarray(curvature, float))
        xi_y = np.asarray(ydot) / speed - np.asarray(psi)
        fx, fy = -p.f11 * xi_x, -p.f22 * xi_y
        if self.saturation:
            eps = shen_hedrick_elkins_factor(np.hypot(fx, fy) / (c.friction * self.Q))
            fx, fy = eps * fx, eps * fy
        else:
            eps = np.ones_like(fx)
        over = np.abs(y) - p.flange_clearance
        flange = c.flange_stiffness * np.maximum(over, 0.0) if self.flange else np.zeros_like(y)
        if self._angle_term:
            tan_l, tan_r = self.geometry.contact_angle_tangents(y)
            angle_force = -self.Q * (tan_l - tan_r)
        else:  # equal contact angles (the conical wheelset): their lateral forces cancel
            tan_l = tan_r = np.full_like(y, self.geometry.conicity)
            angle_force = 0.0
        sgn = np.sign(y)
        lateral = 2.0 * fy + angle_force - sgn * flange
        yaw = 2.0 * p.a0 * fx
        # each wheel's force on its rail, outwards positive: the left rail's outward is +y, the right's -y
        Y_left = -fy + self.Q * tan_l + np.where(y > 0, flange, 0.0)
        Y_right = fy + self.Q * tan_r + np.where(y < 0, flange, 0.0)
        return WheelsetContactForces(lateral=lateral, yaw=yaw, flange=flange, flange_contact=over > 0,
                                     Y_left=Y_left, Y_right=Y_right, Q=self.Q, xi_x=xi_x, xi_y=xi_y,
                                     saturation=eps)

    def _forces_few(self, y, psi, ydot, psidot, speed, curvature):
        """:meth:`forces` of a few wheelsets (1-D ``y``) on plain floats: the same arithmetic, a fraction of
        the numpy calls' overhead (the vehicle FMU asks for the contact quantities at every recorded row)."""
        n = y.size
        a0, r0, f11, f22, Q, inv_mu_q, kf, yf = self._kernel_constants
        geometry = self.geometry
        lam = geometry.conicity
        rows = [[0.0] * n for _ in range(10)]
        lateral, yaw, flange, over_row, Y_left, Y_right, xi_xs, xi_ys, eps_row, _ = rows
        saturation, with_flange, angle = self.saturation, self.flange, self._angle_term
        mu_q = self.contact.friction * Q
        for w, (yw, psi_w, yd, pd, kappa) in enumerate(zip(y.tolist(), _floats(psi, n), _floats(ydot, n),
                                                           _floats(psidot, n), _floats(curvature, n))):
            xi_x = geometry.terms(yw)[0] / (2.0 * r0) + a0 * pd / speed + a0 * kappa
            xi_y = yd / speed - psi_w
            fx, fy = -f11 * xi_x, -f22 * xi_y
            eps = 1.0
            if saturation:
                beta = math.hypot(fx, fy) / mu_q
                eps = 1.0 - beta / 3.0 + beta * beta / 27.0 if beta < 3.0 else 1.0 / beta
                fx, fy = eps * fx, eps * fy
            over = abs(yw) - yf
            f_flange = kf * over if (with_flange and over > 0.0) else 0.0
            if angle:
                tan_l, tan_r = geometry.angle_tangents(yw)
                angle_force = -Q * (tan_l - tan_r)
            else:
                tan_l = tan_r = lam
                angle_force = 0.0
            sgn = 1.0 if yw > 0.0 else -1.0 if yw < 0.0 else 0.0
            lateral[w] = 2.0 * fy + angle_force - sgn * f_flange
            yaw[w] = 2.0 * a0 * fx
            flange[w], over_row[w] = f_flange, over
            Y_left[w] = -fy + Q * tan_l + (f_flange if yw > 0.0 else 0.0)
            Y_right[w] = fy + Q * tan_r + (f_flange if yw < 0.0 else 0.0)
            xi_xs[w], xi_ys[w], eps_row[w] = xi_x, xi_y, eps
        a = np.array(rows[:9])
        return WheelsetContactForces(lateral=a[0], yaw=a[1], flange=a[2], flange_contact=a[3] > 0.0, Y_left=a[4],
                                     Y_right=a[5], Q=self.Q, xi_x=a[6], xi_y=a[7], saturation=a[8])

    def generalised_forces(self, y, psi, ydot, psidot, speed, curvature=0.0):
        """(F_y [N], M_z [N*m]) on the wheelsets: ``lateral`` and ``yaw`` of :meth:`forces`."""
        f = self.forces(y, psi, ydot, psidot, speed, curvature)
        return f.lateral, f.yaw

    def correction_forces(self, y, psi, ydot, psidot, speed, curvature, conicity):
        """(F_y, M_z) of :meth:`generalised_forces` less the linear ones of :func:`linear_wheelset_forces` at
        ``conicity`` [N, N*m], in one pass (the time integrator's inner loop; equal to the difference of the
        two to rounding, tested)."""
        p, c = self.params, self.contact
        common = p.a0 * psidot / speed + p.a0 * curvature
        xi_lin = (conicity / p.r0) * y + common
        xi_x = self.geometry.rolling_radius_difference(y) * (0.5 / p.r0) + common
        xi_y = ydot / speed - psi
        fx, fy = -p.f11 * xi_x, -p.f22 * xi_y
        if self.saturation:
            eps = shen_hedrick_elkins_factor(np.hypot(fx, fy) * (1.0 / (c.friction * self.Q)))
            lateral = 2.0 * fy * (eps - 1.0)
            yaw = 2.0 * p.a0 * (eps * fx + p.f11 * xi_lin)
        else:
            lateral = np.zeros_like(fy)
            yaw = 2.0 * p.a0 * p.f11 * (xi_lin - xi_x)
        if self._angle_term:
            lateral = lateral - self.Q * self.geometry.contact_angle_difference(y)
        if self.flange:
            lateral = lateral - np.sign(y) * c.flange_stiffness * np.maximum(np.abs(y) - p.flange_clearance, 0.0)
        return lateral, yaw


    def correction_terms(self, z, speed, curvature, alignment, conicity, jacobian=True):
        """dQ = :meth:`correction_forces` of n wheelsets and its analytic Jacobian, on plain floats.

        The time integrator's inner loop (:class:`vehicle_fmu.nonlinear.ImplicitContactStepper`): for a few
        wheelsets a loop over Python floats costs a fraction of the same arithmetic as numpy calls on
        (n,) arrays, whose cost is the per-call overhead. Equal to :meth:`correction_forces` to rounding and
        its Jacobian to the exact derivatives of the same formulas (tested against finite differences).

        With f = (f_x, f_y) = (-f11 xi_x, -f22 xi_y) a wheel's linear Kalker force, beta = |f| / (mu Q) and
        eps(beta) the Shen-Hedrick-Elkins factor::

            dF_y = 2 f_y (eps - 1) - Q dtan(y) - sign(y) k_f max(|y| - y_f, 0)
            dM_z = 2 a0 (eps f_x + f11 xi_lin),        xi_lin = lambda y / r0 + a0 psi'/v + a0 kappa
            d eps / d f = eps'(beta) f / (mu Q |f|)    (0 at f = 0, where the products with f vanish)

        and the chain rule through xi_x = Delta r(y)/(2 r0) + a0 psi'/v + a0 kappa, xi_y = y'/v - psi
        (geometry slopes from :meth:`ContactGeometry.terms`). Where a kink is met exactly (|y| = y_f,
        beta = 3) the one-sided derivative of the branch taken is returned.

        Parameters
        ----------
        z : sequence of float, length 4 n
            y [m] (from the local frame, before the alignment is taken off), psi [rad], y' [m/s], psi' [rad/s]
            of the n wheelsets, in that order (all y first).
        speed : float
            v [m/s], > 0.
        curvature, alignment : sequence of float, length n
            Track curvature [1/m] and alignment [m] at each wheelset (the contact sees y - alignment).
        conicity : float
            lambda of the linear forces taken off [-].
        jacobian : bool
            Also return the Jacobian.

        Returns
        -------
        dQ : list of float, length 2 n
            dF_y of each wheelset [N], then dM_z [N*m].
        J : list of float, length 8 n, or None
            Per wheelset, d(dF_y)/d(y, psi, y', psi') then d(dM_z)/d(y, psi, y', psi')
            [N/m, N/rad, N*s/m, N*s/rad; N, N*m/rad, N*s, N*m*s/rad].
        """
        a0, r0, f11, f22, Q, inv_mu_q, kf, yf = self._kernel_constants
        n = len(curvature)
        inv_v = 1.0 / speed
        half_r0, lam_r0 = 0.5 / r0, conicity / r0
        terms = self.geometry.terms
        angle, saturation, flange = self._angle_term, self.saturation, self.flange
        two_a0 = 2.0 * a0
        lin_y, lin_pd = two_a0 * f11 * lam_r0, two_a0 * f11 * a0 * inv_v  # of the linear moment taken off
        gx_pd = -f11 * a0 * inv_v  # d f_x / d psi'
        lateral, yaw = [0.0] * n, [0.0] * n
        J = [] if jacobian else None
        for w in range(n):
            y = z[w] - alignment[w]
            common = a0 * (z[3 * n + w] * inv_v + curvature[w])
            dr, dr_slope, dt, dt_slope = terms(y)
            fx = -f11 * (dr * half_r0 + common)
            fy = -f22 * (z[2 * n + w] * inv_v - z[n + w])
            if saturation:
                fr = math.sqrt(fx * fx + fy * fy)
                beta = fr * inv_mu_q
                if beta < 3.0:
                    eps = 1.0 - beta / 3.0 + beta * beta / 27.0
                    eps_slope = -1.0 / 3.0 + 2.0 * beta / 27.0
                else:
                    eps = 1.0 / beta
                    eps_slope = -1.0 / (beta * beta)
                D = eps_slope * inv_mu_q / fr if fr > 0.0 else 0.0
            else:
                eps, D = 1.0, 0.0
            lat = 2.0 * fy * (eps - 1.0)
            kfl = 0.0
            if angle:
                lat -= Q * dt
            if flange:
                over = abs(y) - yf
                if over > 0.0:
                    lat -= kf * over if y > 0.0 else -kf * over
                    kfl = kf
            lateral[w] = lat
            yaw[w] = two_a0 * (eps * fx + f11 * (lam_r0 * y + common))
            if jacobian:
                dfx, dfy = D * fx, D * fy
                l_fx, l_fy = 2.0 * fy * dfx, 2.0 * (eps - 1.0) + 2.0 * fy * dfy   # d dF_y / d f
                m_fx, m_fy = two_a0 * (eps + fx * dfx), two_a0 * fx * dfy         # d dM_z / d f
                gx_y = -f11 * dr_slope * half_r0                                   # d f_x / d y
                lat_y = l_fx * gx_y - kfl
                if angle:
                    lat_y -= Q * dt_slope
                J += (lat_y, l_fy * f22, -l_fy * f22 * inv_v, l_fx * gx_pd,
                      m_fx * gx_y + lin_y, m_fy * f22, -m_fy * f22 * inv_v, m_fx * gx_pd + lin_pd)
        return lateral + yaw, J


#: :meth:`WheelsetContact.forces` of at most this many wheelsets (a 1-D ``y``) runs on plain floats
FEW_WHEELSETS = 8


def _floats(a, n):
    """``a`` (a scalar or n values) as a list of n floats."""
    if isinstance(a, np.ndarray) and a.shape == (n,):
        return a.tolist()
    return np.broadcast_to(np.asarray(a, float), (n,)).tolist()


def safety_summary(forces: WheelsetContactForces, contact: ContactParameters, sample_time: float | None = None,
                   leading: int = 0) -> dict:
    """Summary of the safety quantities over a run (issue 12's summary keys, in SI units).

    Parameters
    ----------
    forces : WheelsetContactForces
        Of a run, arrays (n_samples, 4) (or (4,) for one state).
    contact : ContactParameters
        Flange angle and friction of the Nadal limit.
    sample_time : float, optional
        Time between samples [s], for the flange-contact time.
    leading : int
        Column of the leading wheelset (0: wheelset 1 when running forwards).

    Returns
    -------
    dict
        ``flange_contact_time_s`` (samples with any wheelset in flange contact times sample_time; None
        without sample_time), ``max_flange_force_N`` (any wheelset), ``max_lateral_wheel_force_N`` and
        ``vertical_wheel_force_N`` of the leading wheels, ``max_derailment_quotient`` (leading wheels),
        ``nadal_limit`` and ``nadal_exceeded``.
    """
    flange = np.atleast_2d(forces.flange)
    contact_any = np.atleast_2d(forces.flange_contact).any(axis=1)
    Y = np.maximum(np.atleast_2d(forces.Y_left)[:, leading], np.atleast_2d(forces.Y_right)[:, leading])
    q_max = float(np.max(Y) / forces.Q)
    limit = nadal_limit(contact.flange_angle, contact.friction)
    return {"flange_contact_time_s": None if sample_time is None else float(contact_any.sum() * sample_time),
            "max_flange_force_N": float(flange.max()), "max_lateral_wheel_force_N": float(Y.max()),
            "vertical_wheel_force_N": float(forces.Q), "max_derailment_quotient": q_max,
            "nadal_limit": limit, "nadal_exceeded": bool(q_max > limit)}


def linear_wheelset_forces(params, conicity, y, psi, ydot, psidot, speed, curvature=0.0):
    """The thesis's linear contact forces (F_y, M_z) [N, N*m] (Li, thesis, Eq. 2-13, 2-12a).

    F_y = -2 f22 (y'/v - psi), M_z = -2 a0 f11 (lambda y / r0 + a0 psi'/v + a0 kappa).
    """
    p = params
    lateral = -2.0 * p.f22 * (ydot / speed - psi)
    yaw = -2.0 * p.a0 * p.f11 * (conicity * y / p.r0 + p.a0 * psidot / speed + p.a0 * curvature)
    return lateral, yaw


def nonlinear_contact(params, conicity: float, contact: ContactParameters | None = None) -> WheelsetContact:
    """The issue-12 nonlinear contact of a vehicle at small-amplitude conicity ``conicity`` [-].

    :class:`ParametricTread` with the rise and exponent of ``contact``, saturating creep, flange spring.
    """
    contact = contact or ContactParameters()
    problems = contact.problems()
    if problems:
        raise ParameterError(problems)
    tread = ParametricTread(conicity, params.flange_clearance, params.a0, contact.conicity_rise,
                            contact.tread_exponent)
    return WheelsetContact(params, tread, contact)


def linear_contact(params, conicity: float) -> WheelsetContact:
    """The thesis's linear contact expressed as a :class:`WheelsetContact` (conical, linear creep, no flange)."""
    return WheelsetContact(params, LinearGeometry(conicity, params.a0), ContactParameters(), saturation=False,
                           flange=False)


__all__ = [
    "CONTACT_PARAMETER_SOURCES", "CONTACT_PARAMETER_SPECS", "contact_parameters", "ContactParameters", "ContactGeometry", "ParametricTread", "LinearGeometry",
    "TabulatedGeometry", "WheelsetContact", "WheelsetContactForces", "equivalent_conicity", "linear_contact",
    "linear_wheelset_forces", "nadal_limit", "nonlinear_contact", "pure_rolling_radius",
    "safety_summary", "saturated_creep_forces", "shen_hedrick_elkins_factor", "static_wheel_load",
]
