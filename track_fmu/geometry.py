"""Planar track geometry: straights, transitions, curves and whole routes.

A route is a sequence of sections laid end to end along the track-centre-line
arc length ``s`` [m], starting at ``s = 0``.  Every quantity is a closed-form
function of ``s`` inside each section, so the geometry is exact (to rounding)
everywhere, including the cubic-parabola transition of Li, thesis, Eq. (2-6)
to (2-9).

Conventions
-----------
* Right-handed axes: ``x`` forward along the track, ``y`` to the left, ``z``
  up.  Yaw (heading) is positive anticlockwise seen from above.
* ``direction = +1`` is a left-hand curve (centre of curvature at ``+y``,
  positive curvature), ``direction = -1`` a right-hand curve.  Reverse curves
  are consecutive sections with opposite directions.
* Curvature ``kappa`` [1/m] is signed (``+`` = left); heading ``psi`` [rad]
  is the integral of curvature over arc length, ``psi(0) = 0``.
* Cant is an *angle* [rad].  A section's ``cant`` argument is the
  superelevation of the outer rail (positive = outer rail raised, the normal
  case).  :meth:`Route.cant` returns it *signed like the curvature*
  (``direction * cant``), so that the cant deficiency is
  ``phi_d = v**2 * kappa / g - phi_r`` (Li, thesis, Eq. (1-2)) with the same
  sign as the curvature when the cant is deficient.  The roll of the track
  plane about ``+x`` is therefore ``-phi_r`` (left rail down on a left curve).
* Transitions ramp the cant linearly in arc length from 0 at their
  zero-curvature end to the signed cant of the adjoining curve.
* Before ``s = 0`` the track is a straight along ``+x`` through the origin;
  beyond the route's end it continues straight with the final heading
  (documented extension, never an error).
* Sections are numbered from 0 (``route.sections[i]``), in messages too.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Tuple

import numpy as np
from scipy import optimize, special

from bogie_core.errors import RouteError

__all__ = [
    "RouteError",
    "Section",
    "Straight",
    "CubicParabolaTransition",
    "ClothoidTransition",
    "Curve",
    "Route",
    "local_frame_offsets",
    "local_frame_rates",
    "cubic_parabola_end_radius",
    "cubic_parabola_y_L",
    "CURVATURE_MATCH_RTOL",
]

#: Relative tolerance on the curvature match at a transition joint, and on the
#: consistency of a cubic parabola's ``end_radius`` with its ``y_L``.  The
#: thesis rounds the end radius of its own transition (305.3 m) to 305 m
#: (Li, thesis, §2.2), so 1 % is accepted; the tiny curvature jump is kept as is.
CURVATURE_MATCH_RTOL = 1e-2

#: Largest cant angle [rad] accepted (about 17 degrees); larger values are
#: almost certainly a cant given in mm or m of superelevation by mistake.
MAX_CANT = 0.3


# --------------------------------------------------------------------------
# validation helpers
# --------------------------------------------------------------------------

def _is_real(value) -> bool:
    return (isinstance(value, (int, float, np.integer, np.floating))
            and not isinstance(value, (bool, np.bool_)))


def _check_positive(name, value, problems, unit="m"):
    if not _is_real(value):
        problems.append(f"{name} must be a number [{unit}], got {value!r}")
    elif not np.isfinite(value) or value <= 0:
        problems.append(f"{name} must be > 0 [{unit}], got {value!r}")


def _check_direction(value, problems):
    if not _is_real(value) or value not in (1, -1):
        problems.append(
            f"direction must be +1 (left-hand) or -1 (right-hand), got {value!r}")


def _check_bool(name, value, problems):
    if not isinstance(value, (bool, np.bool_)):
        problems.append(f"{name} must be True or False, got {value!r}")


def _as_array(s):
    return np.asarray(s, dtype=float)


def _scalar_or_array(a):
    a = np.asarray(a)
    return a[()] if a.ndim == 0 else a


# --------------------------------------------------------------------------
# cubic parabola helpers (Li, thesis, Eq. (2-6)..(2-9))
# --------------------------------------------------------------------------

# Largest slope 3*y_L/L at x = L for which the curvature of Eq. (2-9) still
# rises monotonically along the whole transition: d(kappa)/dx = 0 where
# (3 y_L x^2/L^3)^2 = 1/5.
_CUBIC_MAX_END_SLOPE = 1.0 / np.sqrt(5.0)


def cubic_parabola_end_radius(length, y_L):
    """Radius at the end (x = L) of the cubic parabola y = y_L x^3 / L^3.

    Li, thesis, Eq. (2-9) evaluated at x = L:
    ``1/R = 6 y_L / L^2 / (1 + 9 y_L^2 / L^2)^1.5``.

    Parameters
    ----------
    length : float
        Abscissa extent L of the parabola along its initial tangent [m].
    y_L : float
        Lateral offset of the parabola at x = L [m].

    Returns
    -------
    radius : float
        Radius of curvature at x = L [m].
    """
    u = 3.0 * y_L / length
    return length * (1.0 + u * u) ** 1.5 / (2.0 * u)


def cubic_parabola_y_L(length, end_radius):
    """Offset y_L giving the cubic parabola the curvature 1/end_radius at x = L.

    Solves Li, thesis, Eq. (2-9) at x = L numerically (Brent's method) on the
    branch where the curvature rises monotonically along the transition.

    Parameters
    ----------
    length : float
        Abscissa extent L [m].
    end_radius : float
        Required radius at x = L [m]; must be at least
        ``length * (1 + 1/5)**1.5 / (2/sqrt(5))`` (about 1.47 L).

    Returns
    -------
    y_L : float
        Lateral offset at x = L [m].

    Raises
    ------
    RouteError
        If the radius cannot be reached with monotonic curvature.
    """
    r_min = cubic_parabola_end_radius(length, _CUBIC_MAX_END_SLOPE * length / 3.0)
    if end_radius < r_min:
        raise RouteError(
            f"cubic_parabola: end_radius must be >= {r_min:.6g} m for length "
            f"{length!r} m (monotonic curvature), got {end_radius!r}")
    if end_radius == r_min:
        return _CUBIC_MAX_END_SLOPE * length / 3.0

    def f(u):  # curvature at x=L times L, minus the target
        return 2.0 * u / (1.0 + u * u) ** 1.5 - length / end_radius

    u = optimize.brentq(f, 0.0, _CUBIC_MAX_END_SLOPE, xtol=1e-15, rtol=1e-15,
                        maxiter=200)
    return u * length / 3.0


# --------------------------------------------------------------------------
# sections
# --------------------------------------------------------------------------

class Section:
    """Base class of route sections (not instantiated directly).

    Every section works in its own local frame: origin at its start point,
    ``x`` along its start tangent, ``sigma`` [m] the arc length from its start.
    The local methods ``_kappa``, ``_theta`` and ``_xy`` are unsigned for
    transitions and then multiplied by the direction in the public ones.
    """

    kind = "section"
    is_transition = False

    # public, signed ----------------------------------------------------
    @property
    def arc_length(self) -> float:
        """Arc length of the section [m]."""
        raise NotImplementedError

    @property
    def start_curvature(self) -> float:
        """Signed curvature at the start of the section [1/m]."""
        return float(self.curvature_local(np.array([0.0]))[0])

    @property
    def end_curvature(self) -> float:
        """Signed curvature at the end of the section [1/m]."""
        return float(self.curvature_local(np.array([self.arc_length]))[0])

    @property
    def heading_change(self) -> float:
        """Signed change of heading over the section [rad]."""
        return float(self.heading_local(np.array([self.arc_length]))[0])

    def curvature_local(self, sigma):
        """Signed curvature inside the section.

        Parameters
        ----------
        sigma : array_like
            Arc length from the section start [m].

        Returns
        -------
        kappa : ndarray
            Curvature [1/m].
        """
        raise NotImplementedError

    def heading_local(self, sigma):
        """Signed heading change from the section start.

        Parameters
        ----------
        sigma : array_like
            Arc length from the section start [m].

        Returns
        -------
        dpsi : ndarray
            Heading change [rad].
        """
        raise NotImplementedError

    def position_local(self, sigma):
        """Position in the section's start frame (origin at its start, x along
        its start tangent, y to the left).

        Parameters
        ----------
        sigma : array_like
            Arc length from the section start [m].

        Returns
        -------
        x, y : ndarray
            Coordinates [m].
        """
        raise NotImplementedError

    def to_dict(self) -> dict:
        """JSON-able description (see :func:`track_fmu.routes.route_to_dict`)."""
        raise NotImplementedError

    def _raise_if(self, problems):
        if problems:
            raise RouteError([f"{self.kind}: {p}" for p in problems])


@dataclass(frozen=True)
class Straight(Section):
    """Straight track.

    Parameters
    ----------
    length : float
        Length [m], > 0.
    """

    length: float
    kind = "straight"

    def __post_init__(self):
        problems = []
        _check_positive("length", self.length, problems)
        self._raise_if(problems)

    @property
    def arc_length(self):
        return float(self.length)

    def curvature_local(self, sigma):
        return np.zeros_like(_as_array(sigma))

    def heading_local(self, sigma):
        return np.zeros_like(_as_array(sigma))

    def position_local(self, sigma):
        sigma = _as_array(sigma)
        return sigma.copy(), np.zeros_like(sigma)

    def to_dict(self):
        return {"type": self.kind, "length": float(self.length)}


@dataclass(frozen=True)
class Curve(Section):
    """Circular curve of constant radius.

    Parameters
    ----------
    length : float
        Arc length [m], > 0.
    radius : float
        Radius [m], > 0.
    direction : int
        +1 left-hand (centre at +y), -1 right-hand.
    cant : float
        Superelevation of the outer rail as an angle [rad] (positive = outer
        rail raised); ``|cant| <= 0.3`` rad.
    """

    length: float
    radius: float
    direction: int = 1
    cant: float = 0.0
    kind = "curve"

    def __post_init__(self):
        problems = []
        _check_positive("length", self.length, problems)
        _check_positive("radius", self.radius, problems)
        _check_direction(self.direction, problems)
        if not _is_real(self.cant) or not np.isfinite(self.cant):
            problems.append(f"cant must be a finite angle [rad], got {self.cant!r}")
        elif abs(self.cant) > MAX_CANT:
            problems.append(
                f"cant is an angle [rad] and must satisfy |cant| <= {MAX_CANT}, "
                f"got {self.cant!r} (superelevation given in mm or m?)")
        self._raise_if(problems)
        object.__setattr__(self, "direction", int(self.direction))

    @property
    def arc_length(self):
        return float(self.length)

    @property
    def curvature(self) -> float:
        """Signed curvature ``direction / radius`` [1/m]."""
        return self.direction / float(self.radius)

    def curvature_local(self, sigma):
        return np.full_like(_as_array(sigma), self.curvature)

    def heading_local(self, sigma):
        return _as_array(sigma) * self.curvature

    def position_local(self, sigma):
        sigma = _as_array(sigma)
        r = float(self.radius)
        half = sigma / (2.0 * r)
        x = r * np.sin(2.0 * half)
        y = self.direction * 2.0 * r * np.sin(half) ** 2   # r (1 - cos) without cancellation
        return x, y

    def to_dict(self):
        return {"type": self.kind, "length": float(self.length),
                "radius": float(self.radius), "direction": int(self.direction),
                "cant": float(self.cant)}


class _Transition(Section):
    """Shared machinery of transitions.

    Subclasses provide the *entry* geometry (curvature rising from 0 at
    ``w = 0`` to 1/R at ``w = S``), unsigned, as ``_kappa_e(w)``,
    ``_theta_e(w)`` and ``_xy_e(w)`` with ``w`` the arc length from the
    zero-curvature end.  An exit transition (``exit=True``) is its mirror
    image, traversed from the curve end:

        kappa(sigma) = kappa_e(S - sigma)
        theta(sigma) = Theta - theta_e(S - sigma),   Theta = theta_e(S)
        (x, y)(sigma) = R(Theta) . M . (E(S) - E(S - sigma)),

    with ``M`` the reflection ``y -> -y`` and ``R`` a rotation, which follows
    from integrating (cos theta, sin theta) over the substituted variable.
    """

    is_transition = True

    @property
    def end_radius_actual(self) -> float:
        """Radius at the curve end of the transition [m]."""
        raise NotImplementedError

    @property
    def curve_end_curvature(self) -> float:
        """Signed curvature at the curve end of the transition [1/m]."""
        return self.direction / self.end_radius_actual

    def _total_theta(self):
        return float(self._theta_e(np.array([self.arc_length]))[0])

    def curvature_local(self, sigma):
        sigma = _as_array(sigma)
        w = self.arc_length - sigma if self.exit else sigma
        return self.direction * self._kappa_e(w)

    def heading_local(self, sigma):
        sigma = _as_array(sigma)
        if self.exit:
            th = self._total_theta() - self._theta_e(self.arc_length - sigma)
        else:
            th = self._theta_e(sigma)
        return self.direction * th

    def position_local(self, sigma):
        sigma = _as_array(sigma)
        if self.exit:
            big_s = self.arc_length
            xe, ye = self._xy_e(np.array([big_s]))
            xw, yw = self._xy_e(big_s - sigma)
            dx, dy = xe[0] - xw, ye[0] - yw
            th = self._total_theta()
            c, s = np.cos(th), np.sin(th)
            x = c * dx + s * dy
            y = s * dx - c * dy
        else:
            x, y = self._xy_e(sigma)
        return x, self.direction * y


@dataclass(frozen=True)
class ClothoidTransition(_Transition):
    """Clothoid (Euler spiral) transition: curvature linear in arc length.

    Parameters
    ----------
    length : float
        Arc length S [m], > 0.
    end_radius : float
        Radius at the curve end of the transition [m], > 0.
    direction : int
        +1 left-hand, -1 right-hand.
    exit : bool
        False: from straight into curve (curvature rising 0 -> 1/R);
        True: from curve out to straight (falling 1/R -> 0, mirror image).

    Notes
    -----
    Entry geometry with ``A^2 = R S``: ``kappa = w / A^2``,
    ``theta = w^2 / (2 A^2)`` and position
    ``sqrt(pi) A (C(z), S(z))``, ``z = w / (sqrt(pi) A)`` (Fresnel integrals).
    """

    length: float
    end_radius: float
    direction: int = 1
    exit: bool = False
    kind = "clothoid"

    def __post_init__(self):
        problems = []
        _check_positive("length", self.length, problems)
        _check_positive("end_radius", self.end_radius, problems)
        _check_direction(self.direction, problems)
        _check_bool("exit", self.exit, problems)
        self._raise_if(problems)
        object.__setattr__(self, "direction", int(self.direction))

    @property
    def arc_length(self):
        return float(self.length)

    @property
    def end_radius_actual(self):
        return float(self.end_radius)

    def _a2(self):
        return float(self.end_radius) * float(self.length)

    def _kappa_e(self, w):
        return _as_array(w) / self._a2()

    def _theta_e(self, w):
        w = _as_array(w)
        return w * w / (2.0 * self._a2())

    def _xy_e(self, w):
        scale = np.sqrt(np.pi * self._a2())
        s_f, c_f = special.fresnel(_as_array(w) / scale)
        return scale * c_f, scale * s_f

    def to_dict(self):
        return {"type": self.kind, "length": float(self.length),
                "end_radius": float(self.end_radius),
                "direction": int(self.direction), "exit": bool(self.exit)}


@dataclass(frozen=True)
class CubicParabolaTransition(_Transition):
    """Cubic-parabola transition y = y_L x^3 / L^3 (Li, thesis, Eq. (2-6)).

    Parameters
    ----------
    length : float
        Abscissa extent L of the parabola along its initial tangent [m]
        (the thesis's L = 100 m).  This is *not* the arc length, which is the
        exact integral ``int_0^L sqrt(1 + (dy/dx)^2) dx`` (slightly longer;
        see :attr:`arc_length`).
    end_radius : float or None
        Radius at x = L [m].  Used to solve for ``y_L`` when ``y_L`` is None;
        when both are given it must agree with Eq. (2-9) at x = L within
        :data:`CURVATURE_MATCH_RTOL` (a consistency check only: the shape is
        then set by ``y_L``).
    direction : int
        +1 left-hand, -1 right-hand.
    y_L : float or None
        Lateral offset at x = L [m] (thesis: 5.7 m, giving R = 305.3 m).
    exit : bool
        False: straight into curve; True: curve out to straight (mirror image).

    Notes
    -----
    With ``a = 3 y_L / L^3`` (thesis sign: its y axis points away from the
    curve centre, ours towards it):

    * heading (exact tangent angle) ``theta = atan(a x^2)``; its small-angle
      form is Li, thesis, Eq. (2-8), ``psi_r = 3 y_L x^2 / L^3``;
    * curvature ``2 a x / (1 + a^2 x^4)^1.5``, Li, thesis, Eq. (2-9);
    * arc length ``s(x) = x 2F1(-1/2, 1/4; 5/4; -a^2 x^4)`` (closed form of
      the length integral), inverted for x(s) by Newton's method.

    ``y_L`` is restricted to ``3 y_L / L <= 1/sqrt(5)`` so that the
    curvature rises monotonically along the transition.
    """

    length: float
    end_radius: Optional[float] = None
    direction: int = 1
    y_L: Optional[float] = None
    exit: bool = False
    kind = "cubic_parabola"
    _yl: float = field(init=False, repr=False, compare=False, default=0.0)
    _a: float = field(init=False, repr=False, compare=False, default=0.0)
    _s_total: float = field(init=False, repr=False, compare=False, default=0.0)

    def __post_init__(self):
        problems = []
        _check_positive("length", self.length, problems)
        _check_direction(self.direction, problems)
        _check_bool("exit", self.exit, problems)
        if self.end_radius is None and self.y_L is None:
            problems.append("give end_radius or y_L (or both), got neither")
        if self.end_radius is not None:
            _check_positive("end_radius", self.end_radius, problems)
        if self.y_L is not None:
            _check_positive("y_L", self.y_L, problems)
        self._raise_if(problems)

        length = float(self.length)
        if self.y_L is not None:
            yl = float(self.y_L)
            if 3.0 * yl / length > _CUBIC_MAX_END_SLOPE * (1 + 1e-12):
                problems.append(
                    f"y_L must be <= {_CUBIC_MAX_END_SLOPE * length / 3.0:.6g} m "
                    f"(= L/(3 sqrt 5), monotonic curvature), got {self.y_L!r}")
            elif self.end_radius is not None:
                r = cubic_parabola_end_radius(length, yl)
                if abs(r - self.end_radius) > CURVATURE_MATCH_RTOL * r:
                    problems.append(
                        f"end_radius {self.end_radius!r} m is inconsistent with "
                        f"y_L {self.y_L!r} m: Eq. (2-9) gives {r:.6g} m at x = L")
        else:
            try:
                yl = cubic_parabola_y_L(length, float(self.end_radius))
            except RouteError as err:
                problems.extend(p.split(": ", 1)[1] for p in err.problems)
        self._raise_if(problems)

        a = 3.0 * yl / length ** 3
        object.__setattr__(self, "direction", int(self.direction))
        object.__setattr__(self, "_yl", yl)
        object.__setattr__(self, "_a", a)
        object.__setattr__(self, "_s_total", float(self._s_of_x(np.array([length]))[0]))

    # --- parabola in its own abscissa x --------------------------------
    def _s_of_x(self, x):
        x = _as_array(x)
        return x * special.hyp2f1(-0.5, 0.25, 1.25, -(self._a * x * x) ** 2)

    def x_of_s(self, w):
        """Abscissa x [m] at arc length ``w`` [m] from the zero-curvature end.

        Parameters
        ----------
        w : array_like
            Arc length from the straight (zero-curvature) end [m], in
            ``[0, arc_length]``.

        Returns
        -------
        x : ndarray
            Abscissa along the parabola's initial tangent [m].
        """
        w = _as_array(w)
        x = np.array(w, dtype=float, copy=True)      # x <= s: start from above
        a = self._a
        for _ in range(50):
            step = (self._s_of_x(x) - w) / np.sqrt(1.0 + (a * x * x) ** 2)
            x = x - step
            if np.all(np.abs(step) <= 1e-14 * max(float(self.length), 1.0)):
                break
        return x

    @property
    def y_L_actual(self) -> float:
        """Lateral offset at x = L [m] (given, or solved from end_radius)."""
        return self._yl

    @property
    def arc_length(self):
        return self._s_total

    @property
    def end_radius_actual(self):
        return cubic_parabola_end_radius(float(self.length), self._yl)

    def _kappa_e(self, w):
        x = self.x_of_s(w)
        a = self._a
        return 2.0 * a * x / (1.0 + (a * x * x) ** 2) ** 1.5

    def _theta_e(self, w):
        x = self.x_of_s(w)
        return np.arctan(self._a * x * x)

    def _xy_e(self, w):
        x = self.x_of_s(w)
        return x, self._yl * (x / float(self.length)) ** 3

    def to_dict(self):
        return {"type": self.kind, "length": float(self.length),
                "end_radius": None if self.end_radius is None else float(self.end_radius),
                "direction": int(self.direction),
                "y_L": None if self.y_L is None else float(self.y_L),
                "exit": bool(self.exit)}


_SECTION_TYPES = (Straight, Curve, ClothoidTransition, CubicParabolaTransition)


# --------------------------------------------------------------------------
# route
# --------------------------------------------------------------------------

def _label(i, section):
    return f"section {i} ({getattr(section, 'kind', type(section).__name__)})"


def route_problems(sections) -> list:
    """All route-level problems of a sequence of (valid) sections.

    Checks: the sequence is non-empty and holds section objects; a transition
    meets zero curvature at its straight end (a straight, an opposite
    transition, or the route's start/end) and a :class:`Curve` of the same
    direction and matching radius (:data:`CURVATURE_MATCH_RTOL`) at its curve
    end.  Curves may meet straights or curves without a transition
    (curvature jump allowed there).

    Parameters
    ----------
    sections : sequence
        Candidate sections; ``None`` entries (sections that failed their own
        validation) are skipped, as are the joints next to them.

    Returns
    -------
    problems : list of str
        One message per problem, naming the sections involved.
    """
    problems = []
    sections = list(sections)
    if not sections:
        return ["route needs at least one section, got none"]
    for i, sec in enumerate(sections):
        if sec is not None and not isinstance(sec, _SECTION_TYPES):
            problems.append(f"section {i}: not a section object, got {sec!r}")
    ok = [sec if isinstance(sec, _SECTION_TYPES) else None for sec in sections]
    n = len(ok)
    for i, sec in enumerate(ok):
        if sec is None or not sec.is_transition:
            continue
        curve_side = i - 1 if sec.exit else i + 1
        flat_side = i + 1 if sec.exit else i - 1
        kind_word = "exit" if sec.exit else "entry"
        where = "preceded" if sec.exit else "followed"
        # curve end
        if 0 <= curve_side < n:
            nb = ok[curve_side]
            if nb is not None:
                if not isinstance(nb, Curve):
                    problems.append(
                        f"{_label(i, sec)}: {kind_word} transition must be {where} by a "
                        f"curve, got {_label(curve_side, nb)}")
                elif nb.direction != sec.direction:
                    problems.append(
                        f"{_label(i, sec)}: direction {sec.direction:+d} differs from "
                        f"{_label(curve_side, nb)} direction {nb.direction:+d}")
                else:
                    r_t = sec.end_radius_actual
                    if abs(1.0 / nb.radius - 1.0 / r_t) > CURVATURE_MATCH_RTOL / r_t:
                        problems.append(
                            f"{_label(i, sec)}: radius at its curve end {r_t:.6g} m does "
                            f"not match {_label(curve_side, nb)} radius {nb.radius!r} m")
        else:
            problems.append(
                f"{_label(i, sec)}: {kind_word} transition must be {where} by a curve, "
                f"got the route's {'start' if curve_side < 0 else 'end'}")
        # zero-curvature end
        if 0 <= flat_side < n:
            nb = ok[flat_side]
            if nb is not None:
                flat_ok = isinstance(nb, Straight) or (
                    nb.is_transition and nb.exit != sec.exit)
                if not flat_ok:
                    problems.append(
                        f"{_label(i, sec)}: its zero-curvature end meets "
                        f"{_label(flat_side, nb)}, which has curvature "
                        f"{(nb.start_curvature if sec.exit else nb.end_curvature):.6g} 1/m "
                        f"there (expected a straight or an opposite transition)")
    return problems


@dataclass(frozen=True, eq=False)
class Route:
    """A sequence of sections along arc length s [m] from s = 0.

    Parameters
    ----------
    sections : sequence of Section
        Straight, Curve, ClothoidTransition, CubicParabolaTransition objects.

    Raises
    ------
    RouteError
        Listing every route-level problem (see :func:`route_problems`).

    Notes
    -----
    All methods are vectorised over ``s`` (array_like [m]) and return arrays
    of the same shape (numpy scalars for scalar input).  Beyond the route's
    end the track continues straight with the final heading and zero cant;
    before ``s = 0`` it is straight along +x.  At a joint the value of the
    *following* section is returned (right-continuous), except at the very
    end ``s = length`` which belongs to the last section.
    """

    sections: Tuple[Section, ...]
    starts: np.ndarray = field(init=False, repr=False)
    _psi0: np.ndarray = field(init=False, repr=False)
    _x0: np.ndarray = field(init=False, repr=False)
    _y0: np.ndarray = field(init=False, repr=False)
    _cant0: np.ndarray = field(init=False, repr=False)
    _cant1: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        sections = tuple(self.sections) if isinstance(self.sections, (list, tuple)) \
            else self.sections
        if not isinstance(sections, tuple):
            raise RouteError(f"sections must be a list or tuple, got {type(sections).__name__}")
        problems = route_problems(sections)
        if problems:
            raise RouteError(problems)
        object.__setattr__(self, "sections", sections)
        n = len(sections)
        lengths = np.array([sec.arc_length for sec in sections])
        starts = np.concatenate([[0.0], np.cumsum(lengths)])
        psi0 = np.zeros(n + 1)
        x0 = np.zeros(n + 1)
        y0 = np.zeros(n + 1)
        for i, sec in enumerate(sections):
            lx, ly = sec.position_local(np.array([sec.arc_length]))
            c, s = np.cos(psi0[i]), np.sin(psi0[i])
            x0[i + 1] = x0[i] + c * lx[0] - s * ly[0]
            y0[i + 1] = y0[i] + s * lx[0] + c * ly[0]
            psi0[i + 1] = psi0[i] + sec.heading_change
        cant0 = np.zeros(n)
        cant1 = np.zeros(n)
        for i, sec in enumerate(sections):
            if isinstance(sec, Curve):
                cant0[i] = cant1[i] = sec.direction * sec.cant
            elif sec.is_transition:
                if sec.exit:
                    nb = sections[i - 1]
                    cant0[i] = nb.direction * nb.cant
                else:
                    nb = sections[i + 1]
                    cant1[i] = nb.direction * nb.cant
        for name, val in (("starts", starts), ("_psi0", psi0), ("_x0", x0),
                          ("_y0", y0), ("_cant0", cant0), ("_cant1", cant1)):
            val.setflags(write=False)
            object.__setattr__(self, name, val)

    # ------------------------------------------------------------------
    @property
    def length(self) -> float:
        """Total arc length of the route [m]."""
        return float(self.starts[-1])

    @property
    def final_heading(self) -> float:
        """Heading at the route's end [rad]."""
        return float(self._psi0[-1])

    def section_index(self, s):
        """Index of the section containing arc length s.

        Parameters
        ----------
        s : array_like
            Arc length [m].

        Returns
        -------
        index : ndarray of int
            ``i`` for ``starts[i] <= s < starts[i+1]`` (the last section also
            holds ``s == length``), ``-1`` before the start, ``len(sections)``
            beyond the end.
        """
        s = _as_array(s)
        n = len(self.sections)
        idx = np.searchsorted(self.starts[1:], s, side="right")
        idx = np.where(s == self.length, n - 1, idx)
        idx = np.where(s < 0.0, -1, idx)
        return _scalar_or_array(idx)

    def _dispatch(self, s, func, before, after):
        """Evaluate ``func(section, i, sigma)`` per section, vectorised."""
        s = _as_array(s)
        flat = s.ravel()
        idx = np.atleast_1d(self.section_index(flat))
        out = np.empty_like(flat)
        n = len(self.sections)
        for i in np.unique(idx):
            m = idx == i
            if i < 0:
                out[m] = before(flat[m])
            elif i >= n:
                out[m] = after(flat[m] - self.length)
            else:
                out[m] = func(self.sections[i], i, flat[m] - self.starts[i])
        return _scalar_or_array(out.reshape(s.shape))

    def curvature(self, s):
        """Signed track curvature.

        Parameters
        ----------
        s : array_like
            Arc length [m].

        Returns
        -------
        kappa : ndarray
            Curvature [1/m], + = left-hand (centre of curvature at +y).
        """
        return self._dispatch(s, lambda sec, i, sig: sec.curvature_local(sig),
                              np.zeros_like, np.zeros_like)

    def heading(self, s):
        """Heading of the track centre line (exact integral of the curvature).

        Parameters
        ----------
        s : array_like
            Arc length [m].

        Returns
        -------
        psi : ndarray
            Heading [rad], anticlockwise positive, ``psi(0) = 0``.
        """
        return self._dispatch(
            s, lambda sec, i, sig: self._psi0[i] + sec.heading_local(sig),
            np.zeros_like, lambda d: np.full_like(d, self._psi0[-1]))

    def cant(self, s):
        """Signed cant angle (sign convention of the curvature).

        Parameters
        ----------
        s : array_like
            Arc length [m].

        Returns
        -------
        phi_r : ndarray
            Cant [rad]; positive when the track is banked towards +y (right
            rail raised, as on a left-hand curve).  Linear ramps on
            transitions; the track-plane roll about +x is ``-phi_r``.
        """
        def f(sec, i, sig):
            frac = sig / sec.arc_length
            return self._cant0[i] + (self._cant1[i] - self._cant0[i]) * frac
        return self._dispatch(s, f, np.zeros_like, np.zeros_like)

    def cant_deficiency(self, s, v, g=9.81):
        """Signed cant deficiency angle [rad], Li, thesis, Eq. (1-2).

        ``phi_d = v^2 kappa / g - phi_r`` (thesis: ``-(phi_r - v^2/(g R))``),
        signed like the curvature.

        Parameters
        ----------
        s : array_like
            Arc length [m].
        v : float
            Vehicle speed [m/s].
        g : float
            Gravitational acceleration [m/s^2].

        Returns
        -------
        phi_d : ndarray
            Cant deficiency [rad].
        """
        return v * v * _as_array(self.curvature(s)) / g - _as_array(self.cant(s))

    def position(self, s):
        """Global position of the track centre line.

        Parameters
        ----------
        s : array_like
            Arc length [m].

        Returns
        -------
        X, Y : ndarray
            Coordinates [m] in the frame of the route's start (X along the
            initial tangent, Y to the left).
        """
        s = _as_array(s)
        flat = s.ravel()
        idx = np.atleast_1d(self.section_index(flat))
        gx = np.empty_like(flat)
        gy = np.empty_like(flat)
        n = len(self.sections)
        for i in np.unique(idx):
            m = idx == i
            if i < 0:
                gx[m], gy[m] = flat[m], 0.0
                continue
            if i >= n:
                d = flat[m] - self.length
                lx, ly = d, np.zeros_like(d)
                k = n
            else:
                lx, ly = self.sections[i].position_local(flat[m] - self.starts[i])
                k = i
            c, sn = np.cos(self._psi0[k]), np.sin(self._psi0[k])
            gx[m] = self._x0[k] + c * lx - sn * ly
            gy[m] = self._y0[k] + sn * lx + c * ly
        return (_scalar_or_array(gx.reshape(s.shape)),
                _scalar_or_array(gy.reshape(s.shape)))


# --------------------------------------------------------------------------
# relative local frames
# --------------------------------------------------------------------------

def local_frame_offsets(route, s_ref, x, return_dx=False):
    """Pose of each body's local (radial) track frame in the reference frame.

    The reference body (carbody centre) is at arc length ``s_ref``; a body at
    longitudinal offset ``x`` sits over the track point ``s_ref + x`` (the
    offset is measured along the track).  Its local track frame is the
    tangent frame of the centre line there (Li, thesis, §2.1, Fig. 2.2).
    The result is exact planar geometry (the centre line is integrated in
    closed form), not the small-angle approximation.

    Parameters
    ----------
    route : Route
        Track.
    s_ref : float or array_like
        Arc length of the reference body [m].
    x : array_like
        Longitudinal offsets of the bodies along the track [m], + = ahead;
        broadcast against ``s_ref``.
    return_dx : bool
        Also return the longitudinal coordinate of each body frame origin.

    Returns
    -------
    dpsi : ndarray
        Yaw of each body's local frame relative to the reference frame [rad]
        (``x / R`` on a uniform curve).
    dy : ndarray
        Lateral offset of each body's frame origin in the reference frame
        [m], + = towards +y (the versine ``R (1 - cos(x/R)) ~ x^2/(2R)``,
        towards the curve centre, on a uniform curve).
    dx : ndarray, optional
        Longitudinal coordinate of the origin in the reference frame [m]
        (``R sin(x/R)`` on a uniform curve).
    """
    s_ref = _as_array(s_ref)
    x = _as_array(x)
    s_ref_b, x_b = np.broadcast_arrays(s_ref, x)
    s_body = s_ref_b + x_b
    psi_r = _as_array(route.heading(s_ref_b))
    psi_b = _as_array(route.heading(s_body))
    xr, yr = route.position(s_ref_b)
    xb, yb = route.position(s_body)
    ddx = _as_array(xb) - _as_array(xr)
    ddy = _as_array(yb) - _as_array(yr)
    c, s = np.cos(psi_r), np.sin(psi_r)
    dx = c * ddx + s * ddy
    dy = -s * ddx + c * ddy
    dpsi = psi_b - psi_r
    if return_dx:
        return _scalar_or_array(dpsi), _scalar_or_array(dy), _scalar_or_array(dx)
    return _scalar_or_array(dpsi), _scalar_or_array(dy)


def local_frame_rates(route, s_ref, x, v):
    """Time derivatives of :func:`local_frame_offsets` at speed v.

    The reference body moves along the track at ``ds_ref/dt = v`` with the
    offsets ``x`` fixed.  Analytic and exact (no first-order truncation):

    * ``d(dpsi)/dt = v (kappa(s_ref + x) - kappa(s_ref))``
    * ``d(dy)/dt  = v (sin(dpsi) - kappa(s_ref) dx)``

    (differentiate ``dy = -sin(psi_r) dX + cos(psi_r) dY`` using
    ``dP/ds = (cos psi, sin psi)``); on a uniform curve both vanish.  At a
    curvature jump the right-hand (following-section) curvature is used.

    Parameters
    ----------
    route : Route
        Track.
    s_ref : float or array_like
        Arc length of the reference body [m].
    x : array_like
        Longitudinal offsets of the bodies along the track [m].
    v : float or array_like
        Speed along the track [m/s].

    Returns
    -------
    dpsi_dot : ndarray
        Rate of the relative yaw [rad/s].
    dy_dot : ndarray
        Rate of the relative lateral offset [m/s].
    """
    dpsi, dy, dx = local_frame_offsets(route, s_ref, x, return_dx=True)
    s_ref_b, x_b = np.broadcast_arrays(_as_array(s_ref), _as_array(x))
    k_r = _as_array(route.curvature(s_ref_b))
    k_b = _as_array(route.curvature(s_ref_b + x_b))
    v = _as_array(v)
    return (_scalar_or_array(v * (k_b - k_r)),
            _scalar_or_array(v * (np.sin(dpsi) - k_r * dx)))


_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(24)


def linearised_frame_offsets(route, s_ref, x):
    """Local-frame offsets in the small-angle (linear-model) form.

    The linear vehicle model of Li, thesis, Sec. 2.1 measures every body from
    its local frame with small angles, so the geometry it needs is the
    first-order one:

    - dpsi = theta(s_ref + x) - theta(s_ref) [rad],
    - dy = integral from s_ref to s_ref + x of (theta(s) - theta(s_ref)) ds [m],

    which on a uniform curve is exactly dpsi = x/R and dy = x^2/(2R) (the
    versine the thesis README prescribes), so a vehicle that steers perfectly
    in the linear model also does so here. :func:`local_frame_offsets` gives
    the exact planar pose instead; the two differ by O((x/R)^3).

    Parameters
    ----------
    route : Route
    s_ref : float
        Arc length of the reference body (carbody centre) [m].
    x : array_like
        Offsets of the bodies along the track [m].

    Returns
    -------
    dpsi, dy : ndarray
    """
    x = _as_array(x)
    theta_ref = float(np.asarray(route.heading(float(s_ref))))
    dpsi = _as_array(route.heading(float(s_ref) + x)) - theta_ref
    # Gauss-Legendre on [s_ref, s_ref + x], split at the section joints where the curvature may jump
    # (the heading is smooth within a section, so 24 nodes per piece integrate it to rounding)
    joints = np.append(np.asarray(route.starts, float), route.length)
    dy = np.empty_like(x)
    s0 = float(s_ref)
    for i, xi in enumerate(x):
        lo, hi = sorted((s0, s0 + float(xi)))
        cuts = np.concatenate(([lo], joints[(joints > lo) & (joints < hi)], [hi]))
        total = 0.0
        for a, b in zip(cuts[:-1], cuts[1:]):
            half = 0.5 * (b - a)
            nodes = a + half * (1.0 + _GL_NODES)
            total += half * float((_as_array(route.heading(nodes)) - theta_ref) @ _GL_WEIGHTS)
        dy[i] = total if xi >= 0 else -total
    return dpsi, dy


class FrameTable:
    """Fast tabulated form of :func:`linearised_frame_offsets` for time stepping.

    The heading theta(s) and curvature kappa(s) = theta'(s) are tabulated on
    s_min + k*step; between the nodes theta is the cubic Hermite interpolant
    with those slopes (:class:`scipy.interpolate.CubicHermiteSpline`), its
    integral Theta(s) is that spline's antiderivative, and the curvature
    returned is its derivative, so offsets and rates are mutually consistent.
    On a uniform curve (theta linear) everything is exact; elsewhere the error
    is of order step^4 times the third derivative of the curvature in the
    heading; at a curvature jump (a curve without transition) the curvature is
    smoothed over one step. Outside [s_min, s_max] the end pieces are
    extrapolated.

    Parameters
    ----------
    route : Route
    s_min, s_max : float
        Range of arc length that will be evaluated (bodies included) [m].
    step : float
        Table spacing [m].
    """

    def __init__(self, route, s_min: float, s_max: float, step: float = 0.05):
        from scipy.interpolate import CubicHermiteSpline

        problems = []
        if not (np.isfinite(s_min) and np.isfinite(s_max) and s_max > s_min):
            problems.append(f"frame table range must satisfy s_min < s_max, got {s_min!r}, {s_max!r}")
        if not (np.isfinite(step) and step > 0):
            problems.append(f"frame table step must be > 0 m, got {step!r}")
        if problems:
            raise RouteError(problems)
        n = int(np.ceil((s_max - s_min) / step)) + 1
        self.route = route
        self.s = float(s_min) + float(step) * np.arange(n)
        self.theta = _as_array(route.heading(self.s))
        self.kappa = _as_array(route.curvature(self.s))
        self._heading = CubicHermiteSpline(self.s, self.theta, self.kappa)
        self._curvature = self._heading.derivative()
        # the antiderivative with its constants (the integral up to each node) summed from the pieces' own
        # integrals in one cumulative sum: scipy's chained continuity fix loses ~1e-11 of the local offsets
        # x^2/2R, which are differences of this integral (tests/test_track_fmu.py holds them to 1e-12)
        self._heading_integral = integral = self._heading.antiderivative()
        widths = np.diff(self.s)
        piece = (self._heading.c * widths ** np.array([[4.0], [3.0], [2.0], [1.0]])
                 / np.array([[4.0], [3.0], [2.0], [1.0]])).sum(axis=0)
        integral.c[-1] = np.concatenate(([0.0], np.cumsum(piece[:-1])))

    def heading(self, s):
        """Heading [rad] (cubic Hermite interpolant)."""
        return self._heading(s)

    def heading_integral(self, s):
        """Integral of the interpolated heading from s_min [m*rad]."""
        return self._heading_integral(s)

    def curvature(self, s):
        """Curvature [1/m]: the derivative of :meth:`heading`."""
        return self._curvature(s)

    def offsets(self, s_ref: float, x):
        """(dpsi [rad], dy [m]) of bodies at offsets x [m] from s_ref, as :func:`linearised_frame_offsets`."""
        x = np.asarray(x, float)
        th_ref = self.heading(s_ref)
        dpsi = self.heading(s_ref + x) - th_ref
        dy = self.heading_integral(s_ref + x) - self.heading_integral(s_ref) - x * th_ref
        return dpsi, dy

    def rates(self, s_ref: float, x, v: float):
        """Time derivatives at speed v [m/s] of :meth:`offsets`."""
        x = np.asarray(x, float)
        k_ref = self.curvature(s_ref)
        dpsi_dot = v * (self.curvature(s_ref + x) - k_ref)
        dy_dot = v * (self.heading(s_ref + x) - self.heading(s_ref) - x * k_ref)
        return dpsi_dot, dy_dot
