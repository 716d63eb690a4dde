"""Lateral ride of the 17-DOF vehicle on random track (Li, thesis, §2.7, §5.1, §5.3.1).

Frequency domain (:func:`ride_response`)
----------------------------------------
The equations of motion with the track irregularities as the only input
(Li, thesis, Eq. (2-43)) are ``M q'' + D q' + K q = B u`` with
``D = C + G0/v``, ``K = E + N(lambda)`` and ``u`` the eight track inputs
``y_a1, z_c1, ..., y_a4, z_c4`` (alignment and cross-level at each wheelset,
:func:`vehicle_fmu.assembly.irregularity_input_matrix`, Eq. (2-13c)).

The track is rigid, so wheelset j sees the irregularity wheelset 1 saw
``tau_j = (x_w1 - x_wj) / v`` earlier (Li, thesis, Eq. (2-40)-(2-42)):
``tau = 0, 2a/v, 2 l0/v, (2 l0 + 2a)/v``.  Alignment and cross-level are
uncorrelated (Eq. (2-39)), so the response to each is the response to ONE
scalar input applied at the four wheelsets with these delays.  Per
frequency, with ``P(w) = K - w^2 M + i w D`` (Eq. (2-44)),

    H_a(w) = P(w)^-1 sum_j B[:, y_aj] exp(-i w tau_j)
    H_c(w) = P(w)^-1 sum_j B[:, z_cj] exp(-i w tau_j)

(coordinates per unit alignment / cross-level at wheelset 1), and any output
``r = c . q`` has the one-sided PSD

    S_r(f) = |c . H_a|^2 S_a(f) + |c . H_c|^2 S_c(f),

identical to ``c H S_x H^H c^H`` with the 8x8 input matrix of Eq. (2-39)
(the rank-one structure of Eq. (2-42) is used instead of forming it).
``S(f) = S_spatial(f / v) / v`` (Eq. (2-37), (2-38)), one-sided in
[m^2/Hz], from :mod:`track_fmu.irregularities` (spatial PSDs one-sided in
m^2/(cycles/m); cross-level is the thesis's ``z_c = (z_rR - z_rL)/2`` by
default, see that module).  All frequencies are solved at once by a batched
``numpy.linalg.solve`` on an (n_freq, 17, 17) stack.
:func:`ride_response_naive` is the thesis's way (per-frequency loop,
explicit inverse, full 17x8 transfer matrix, 8x8 input spectral matrix) and
serves only as the reference and the benchmark baseline.

Outputs (Li, thesis, Eq. (5-1)-(5-5), Fig. 5.2)
-----------------------------------------------
* accelerations at the carbody points A..E at x = +l_end, +l0, 0, -l0, -l_end
  [m] and height h0 above the carbody CG:
  ``a = y_b'' + x psi_b'' - h0 phi_b''`` (marker convention of
  :mod:`vehicle_fmu.topology`; the thesis writes ``+ h0 phi_b''``, immaterial
  for its h0 = 0).  Their PSD is ``w^4`` times the displacement PSD
  (Eq. (2-30), (5-3));
* strokes (relative lateral displacements): PS1, PS4 = deformation of the
  primary lateral springs of wheelsets 1 and 4, SS_leading, SS_trailing =
  deformation of the secondary lateral springs of the leading / trailing
  bogie (Eq. (5-4), (5-5); the sign convention of the spring rows is
  immaterial for the PSD).

Indices: weighted rms by Eq. (5-7) (one-third-octave bands, W_i of
Table 5.1, bands 0.1-100 Hz) and by the continuous ISO 2631-1 W_d filter,
both in mg (1 mg = 9.80665e-3 m/s^2); unweighted rms over the analysed band;
stroke rms [mm]; band proportions Eq. (5-16) and their means Eq. (5-17)
(:mod:`bogie.analysis.comfort`).

Time domain (:func:`simulate_ride_time_domain`)
-----------------------------------------------
An independent check of all of the above: the SAME linear model is driven by
irregularities synthesised along the distance s from the same spatial PSDs
over the same band ``[f_min/v, f_max/v]`` cycles/m, evaluated at each
wheelset's own position ``s_j(t) = v t + x_wj`` (so the delays come from the
geometry, not from tau_j), and stepped with the exact first-order-hold
discretisation (:func:`vehicle_fmu.state_space.discretise_foh`; the creep
damping makes the system stiff, so no explicit small-step scheme).  The
accelerations are computed algebraically from the state and the input
(``q'' = M^-1 (B u - D q' - K q)``), not by differentiating.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from bogie_core.errors import InstabilityError, ParameterError
from track_fmu import irregularities as _irr
from vehicle_fmu.assembly import irregularity_input_matrix
from vehicle_fmu.state_space import discretise_foh, force_input_matrix, state_matrix
from vehicle_fmu.topology import DOF_INDEX, N_DOF, make_bodies

from . import comfort

__all__ = [
    "KMH", "MG", "POINTS", "STROKES", "STROKE_ELEMENTS", "RideResult", "RideTimeHistory",
    "point_positions", "acceleration_rows", "stroke_rows", "wheelset_delays", "track_temporal_psd",
    "transfer_functions", "ride_response", "ride_response_naive", "periodic_irregularity_field",
    "simulate_ride_time_domain",
]

#: km/h -> m/s [m/s per km/h].
KMH = 1.0 / 3.6
#: One milli-g [m/s^2] (standard gravity 9.80665 m/s^2 / 1000).
MG = 9.80665e-3
#: Carbody points of Li, thesis, Fig. 5.2 (front end, leading pivot, centre, trailing pivot, tail end).
POINTS = ("A", "B", "C", "D", "E")
#: Stroke outputs (Li, thesis, Eq. (5-4), (5-5)).
STROKES = ("PS1", "PS4", "SS_leading", "SS_trailing")
#: Model element whose deformation is each stroke.
STROKE_ELEMENTS = {
    "PS1": "primary_lateral_w1",
    "PS4": "primary_lateral_w4",
    "SS_leading": "secondary_lateral_TL",
    "SS_trailing": "secondary_lateral_TR",
}
_WHEELSETS = ("w1", "w2", "w3", "w4")
_STABILITY_TOL = 1e-9  # [1/s]


# --------------------------------------------------------------------------
# validation and geometry
# --------------------------------------------------------------------------
def _positive(name, value, unit):
    """Return ``value`` as float, or raise ParameterError naming it."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a finite number > 0 [{unit}], got {value!r}") from None
    if isinstance(value, bool) or not math.isfinite(x) or not x > 0:
        raise ParameterError(f"{name} must be a finite number > 0 [{unit}], got {value!r}")
    return x


def _check_band(f_min, f_max):
    f_min = _positive("f_min", f_min, "Hz")
    f_max = _positive("f_max", f_max, "Hz")
    if not f_max > f_min:
        raise ParameterError(f"f_max must exceed f_min, got f_min={f_min!r} Hz, f_max={f_max!r} Hz")
    return f_min, f_max


def _check_track(track, crosslevel_quantity):
    """Validate the source by asking the irregularity module (its own error on failure)."""
    _irr.alignment_psd(1.0, track)
    _irr.crosslevel_psd(1.0, track, crosslevel_quantity)


def _check_stable(model, speed, conicity):
    A = state_matrix(model, speed, conicity)
    ev = np.linalg.eigvals(A)
    worst = float(ev.real.max())
    if worst > _STABILITY_TOL:
        raise InstabilityError(
            f"the vehicle is unstable at {speed / KMH:g} km/h, conicity {conicity:g} "
            f"(largest eigenvalue real part {worst:.4g} 1/s): a ride response does not exist")
    return A, ev


def point_positions(params) -> dict:
    """Longitudinal positions of the carbody points A..E [m] (Li, thesis, Fig. 5.2).

    Parameters
    ----------
    params : VehicleParameters

    Returns
    -------
    dict
        ``{"A": +l_end, "B": +l0, "C": 0, "D": -l0, "E": -l_end}`` [m],
        relative to the carbody CG, + forward.
    """
    return {"A": params.l_end, "B": params.l0, "C": 0.0, "D": -params.l0, "E": -params.l_end}


def acceleration_rows(model) -> np.ndarray:
    """Output rows of the point accelerations, shape (5, 17).

    ``a_P = row_P . q''`` [m/s^2] with ``row_P`` = 1 on y_b, x_P on psi_b and
    -h0 on phi_b (Li, thesis, Eq. (5-1); marker convention y + x psi - z phi).
    """
    p = model.params
    rows = np.zeros((len(POINTS), N_DOF))
    for i, (name, x) in enumerate(point_positions(p).items()):
        rows[i, DOF_INDEX["y_b"]] = 1.0
        rows[i, DOF_INDEX["psi_b"]] = x
        rows[i, DOF_INDEX["phi_b"]] = -p.h0
    return rows


def stroke_rows(model) -> np.ndarray:
    """Output rows of the strokes PS1, PS4, SS_leading, SS_trailing [m per unit q], shape (4, 17)."""
    return np.array([model.element_row(STROKE_ELEMENTS[s]) for s in STROKES])


def wheelset_delays(params, speed: float) -> np.ndarray:
    """Delays tau_j = (x_w1 - x_wj)/v of the four wheelsets [s] (Li, thesis, Eq. (2-42)).

    Parameters
    ----------
    params : VehicleParameters
    speed : float
        Forward speed [m/s], > 0.

    Returns
    -------
    ndarray, shape (4,)
        ``[0, 2a/v, 2 l0/v, (2 l0 + 2a)/v]`` for the thesis geometry.
    """
    speed = _positive("speed", speed, "m/s")
    bodies = make_bodies(params)
    x = np.array([bodies[w].x for w in _WHEELSETS])
    return (x[0] - x) / speed


def track_temporal_psd(f, speed: float, track: str = "thesis",
                       crosslevel_quantity: str = "half_difference"):
    """Temporal one-sided PSDs of alignment and cross-level seen at speed v.

    Li, thesis, Eq. (2-37), (2-38): ``S(f) = S_spatial(f/v) / v``.

    Parameters
    ----------
    f : array_like
        Frequency [Hz], > 0.
    speed : float
        Forward speed [m/s].
    track : str
        Irregularity source of :mod:`track_fmu.irregularities` (``"thesis"``:
        Eq. (2-35)/(2-36) with Table 2.3; ``"fra1"`` .. ``"fra6"``).
    crosslevel_quantity : {"half_difference", "difference"}
        See :func:`track_fmu.irregularities.crosslevel_psd`.

    Returns
    -------
    S_a, S_c : ndarray
        Alignment and cross-level PSDs [m^2/Hz].
    """
    f = np.asarray(f, dtype=float)
    n = f / speed
    return (_irr.alignment_psd(n, track) / speed,
            _irr.crosslevel_psd(n, track, crosslevel_quantity) / speed)


def _dynamic_matrices(model, speed, conicity):
    K = model.E + model.N(conicity)
    D = model.C + model.G(speed)
    B = irregularity_input_matrix(model.params, conicity)
    return K, D, B


def transfer_functions(model, speed: float, conicity: float, f) -> tuple:
    """Receptances of the 17 coordinates to alignment and cross-level (batched).

    Parameters
    ----------
    model : VehicleModel
    speed : float
        Forward speed [m/s], > 0.
    conicity : float
        Equivalent conicity [-], > 0.
    f : array_like, shape (n,)
        Frequencies [Hz].

    Returns
    -------
    H_a, H_c : ndarray, complex, shape (n, 17)
        ``P(w)^-1 sum_j B[:, j] exp(-i w tau_j)`` with ``P = K - w^2 M + i w D``
        (Li, thesis, Eq. (2-43), (2-44), (2-42)): coordinates [m or rad] per
        metre of alignment (H_a) or cross-level (H_c) at wheelset 1, the other
        wheelsets seeing it delayed by tau_j.  Time dependence exp(+i w t).
    """
    speed = _positive("speed", speed, "m/s")
    conicity = _positive("conicity", conicity, "-")
    f = np.asarray(f, dtype=float)
    w = 2.0 * np.pi * f
    K, D, B = _dynamic_matrices(model, speed, conicity)
    tau = wheelset_delays(model.params, speed)
    phase = np.exp(-1j * np.outer(w, tau))                     # (n, 4)
    rhs = np.stack((phase @ B[:, 0::2].T, phase @ B[:, 1::2].T), axis=-1)  # (n, 17, 2)
    P = K[None] - (w ** 2)[:, None, None] * model.M[None] + (1j * w)[:, None, None] * D[None]
    H = np.linalg.solve(P, rhs)
    return H[..., 0], H[..., 1]


# --------------------------------------------------------------------------
# results
# --------------------------------------------------------------------------
def _readonly(a):
    a = np.array(a)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class RideResult:
    """Frequency-domain ride response (Li, thesis, §5.1, §5.3.1).

    Attributes
    ----------
    speed_kmh : float
        Forward speed [km/h].
    conicity : float
        Equivalent conicity [-].
    track : str
        Irregularity source (:mod:`track_fmu.irregularities`).
    crosslevel_quantity : str
        Cross-level reading (``"half_difference"``: z_c = (z_rR - z_rL)/2).
    f_min, f_max : float
        Analysed band [Hz].
    n_freq : int
        Number of (log-spaced) frequencies.
    method : str
        ``"batched"`` (:func:`ride_response`) or ``"naive"`` (:func:`ride_response_naive`).
    f : ndarray (n_freq,)
        Frequencies [Hz], log-spaced from f_min to f_max.
    point_x : dict
        x of the points A..E [m]; all at height ``h0`` [m] above the carbody CG.
    h0 : float
        Height of the points above the carbody CG [m].
    acceleration_psd : dict of ndarray
        One-sided lateral acceleration PSD at A..E [(m/s^2)^2/Hz].
    stroke_psd : dict of ndarray
        One-sided PSD of PS1, PS4, SS_leading, SS_trailing [m^2/Hz].
    weighted_rms_mg : dict
        Eq. (5-7) weighted rms at A..E [mg], one-third-octave bands 0.1-100 Hz
        with the W_i of Table 5.1.
    weighted_rms_continuous_mg : dict
        Same with the continuous ISO 2631-1 W_d filter [mg].
    rms_mg : dict
        Unweighted rms at A..E over [f_min, f_max] [mg].
    stroke_rms_mm : dict
        Unweighted stroke rms over [f_min, f_max] [mm].
    band_proportions : dict of ndarray (3,)
        Eq. (5-16) proportions theta_1..3 (0.1-0.315, 0.315-4, 4-10 Hz) at A..E [-]
        (NaN when the analysed band does not reach into 0.1-10 Hz).
    mean_band_ratios : ndarray (3,)
        Eq. (5-17) means of theta over the points A, B, C (as the equation writes) [-].
    mean_band_ratios_ACE : ndarray (3,)
        The same over A, C, E (the points §5.3.1's text names) [-].
    H_alignment, H_crosslevel : ndarray complex (n_freq, 17)
        Coordinates per unit alignment / cross-level at wheelset 1 (see
        :func:`transfer_functions`) [m/m or rad/m].
    """

    speed_kmh: float
    conicity: float
    track: str
    crosslevel_quantity: str
    f_min: float
    f_max: float
    n_freq: int
    method: str
    f: np.ndarray
    point_x: dict
    h0: float
    acceleration_psd: dict
    stroke_psd: dict
    weighted_rms_mg: dict
    weighted_rms_continuous_mg: dict
    rms_mg: dict
    stroke_rms_mm: dict
    band_proportions: dict
    mean_band_ratios: np.ndarray
    mean_band_ratios_ACE: np.ndarray
    H_alignment: np.ndarray = field(repr=False)
    H_crosslevel: np.ndarray = field(repr=False)

    @property
    def speed(self) -> float:
        """Forward speed [m/s]."""
        return self.speed_kmh * KMH

    def to_dict(self, include_spectra: bool = False) -> dict:
        """JSON-able summary.

        Parameters
        ----------
        include_spectra : bool
            Also include ``f`` [Hz] and the PSDs (lists of floats).

        Returns
        -------
        dict
            Keys ``speed_kmh``, ``speed_m_s``, ``conicity``, ``track``,
            ``crosslevel_quantity``, ``f_range_hz``, ``f_min_hz``, ``f_max_hz``,
            ``n_freq``, ``method``, ``points_x_m``, ``h0_m``, ``weighted_rms_mg``,
            ``weighted_rms_continuous_mg``, ``rms_mg``, ``stroke_rms_mm``,
            ``bands_hz``, ``band_proportions``, ``mean_band_ratios``,
            ``mean_band_ratios_ACE``, ``units`` (and ``spectra``).
        """
        out = {
            "speed_kmh": float(self.speed_kmh),
            "speed_m_s": float(self.speed),
            "conicity": float(self.conicity),
            "track": self.track,
            "crosslevel_quantity": self.crosslevel_quantity,
            "f_range_hz": [float(self.f_min), float(self.f_max)],
            "f_min_hz": float(self.f_min),
            "f_max_hz": float(self.f_max),
            "n_freq": int(self.n_freq),
            "method": self.method,
            "points_x_m": {k: float(v) for k, v in self.point_x.items()},
            "h0_m": float(self.h0),
            "weighted_rms_mg": {k: float(v) for k, v in self.weighted_rms_mg.items()},
            "weighted_rms_continuous_mg": {k: float(v) for k, v in self.weighted_rms_continuous_mg.items()},
            "rms_mg": {k: float(v) for k, v in self.rms_mg.items()},
            "stroke_rms_mm": {k: float(v) for k, v in self.stroke_rms_mm.items()},
            "bands_hz": [list(map(float, b)) for b in comfort.THESIS_RIDE_BANDS],
            "band_proportions": {k: [_num(x) for x in v] for k, v in self.band_proportions.items()},
            "mean_band_ratios": [_num(x) for x in self.mean_band_ratios],
            "mean_band_ratios_ACE": [_num(x) for x in self.mean_band_ratios_ACE],
            "units": {"weighted_rms_mg": "mg (1 mg = 9.80665e-3 m/s^2)", "stroke_rms_mm": "mm",
                      "acceleration_psd": "(m/s^2)^2/Hz", "stroke_psd": "m^2/Hz", "f": "Hz"},
        }
        if include_spectra:
            out["spectra"] = {
                "f": self.f.tolist(),
                "acceleration_psd": {k: v.tolist() for k, v in self.acceleration_psd.items()},
                "stroke_psd": {k: v.tolist() for k, v in self.stroke_psd.items()},
            }
        return out


def _proportions(f, psd):
    """Eq. (5-16) proportions, NaN when the analysed band misses 0.1-10 Hz."""
    try:
        return comfort.band_proportions(f, psd)
    except ParameterError:
        return np.full(len(comfort.THESIS_RIDE_BANDS), np.nan)


def _num(x):
    """float for JSON, None for NaN."""
    x = float(x)
    return x if math.isfinite(x) else None


def _summarise(model, speed_kmh, conicity, track, quantity, f_min, f_max, f, acc_psd, stroke_psd,
               H_a, H_c, method):
    """Build a RideResult from the PSDs (shared by the batched and naive routes)."""
    acc = {p: _readonly(acc_psd[i]) for i, p in enumerate(POINTS)}
    strokes = {s: _readonly(stroke_psd[i]) for i, s in enumerate(STROKES)}
    w_rms = {p: comfort.weighted_rms_third_octave(f, acc[p]) / MG for p in POINTS}
    w_cont = {p: comfort.weighted_rms_continuous(f, acc[p]) / MG for p in POINTS}
    rms = {p: float(np.sqrt(np.trapezoid(acc[p], f))) / MG for p in POINTS}
    s_rms = {s: float(np.sqrt(np.trapezoid(strokes[s], f))) * 1e3 for s in STROKES}
    props = {p: _readonly(_proportions(f, acc[p])) for p in POINTS}
    mean_abc = _readonly(np.mean([props[p] for p in ("A", "B", "C")], axis=0))
    mean_ace = _readonly(np.mean([props[p] for p in ("A", "C", "E")], axis=0))
    return RideResult(
        speed_kmh=float(speed_kmh), conicity=float(conicity), track=track, crosslevel_quantity=quantity,
        f_min=float(f_min), f_max=float(f_max), n_freq=int(f.size), method=method, f=_readonly(f),
        point_x=point_positions(model.params), h0=float(model.params.h0), acceleration_psd=acc,
        stroke_psd=strokes, weighted_rms_mg=w_rms, weighted_rms_continuous_mg=w_cont, rms_mg=rms,
        stroke_rms_mm=s_rms, band_proportions=props, mean_band_ratios=mean_abc,
        mean_band_ratios_ACE=mean_ace, H_alignment=_readonly(H_a), H_crosslevel=_readonly(H_c),
    )


def _prepare(model, speed_kmh, conicity, track, f_min, f_max, n_freq, crosslevel_quantity):
    speed_kmh = _positive("speed_kmh", speed_kmh, "km/h")
    conicity = _positive("conicity", conicity, "-")
    f_min, f_max = _check_band(f_min, f_max)
    if isinstance(n_freq, bool) or not isinstance(n_freq, (int, np.integer)) or n_freq < 2:
        raise ParameterError(f"n_freq must be an integer >= 2, got {n_freq!r}")
    _check_track(track, crosslevel_quantity)
    speed = speed_kmh * KMH
    _check_stable(model, speed, conicity)
    f = np.geomspace(f_min, f_max, int(n_freq))
    return speed_kmh, speed, conicity, f_min, f_max, f


def ride_response(model, speed_kmh: float, conicity: float, track: str = "thesis", f_min: float = 0.1,
                  f_max: float = 100.0, n_freq: int = 2000, *,
                  crosslevel_quantity: str = "half_difference") -> RideResult:
    """Frequency-domain lateral ride response (Li, thesis, §2.7, Eq. (5-1)-(5-7), (5-16), (5-17)).

    Parameters
    ----------
    model : VehicleModel
        From :func:`vehicle_fmu.assembly.build_vehicle`.
    speed_kmh : float
        Forward speed [km/h], finite, > 0.
    conicity : float
        Equivalent conicity lambda [-], finite, > 0.
    track : str
        Irregularity source (``"thesis"`` or ``"fra1"`` .. ``"fra6"``).
    f_min, f_max : float
        Analysed band [Hz] (default 0.1-100 Hz as in §5.3.1).  The spatial
        band is ``[f_min/v, f_max/v]`` cycles/m.
    n_freq : int
        Number of log-spaced frequencies.
    crosslevel_quantity : {"half_difference", "difference"}
        Cross-level reading, see :func:`track_fmu.irregularities.crosslevel_psd`.

    Returns
    -------
    RideResult

    Raises
    ------
    ParameterError
        Non-finite or non-positive speed, conicity, band; bad n_freq.
    bogie_core.errors.ParameterError
        Unknown track source or cross-level quantity.
    InstabilityError
        The vehicle is unstable at this speed and conicity.

    Notes
    -----
    One batched solve of ``P(w) H = [b_a(w), b_c(w)]`` over all frequencies
    (see :func:`transfer_functions`), then ``S = w^4 (|c.H_a|^2 S_a + |c.H_c|^2 S_c)``
    for the accelerations (Eq. (2-30), (5-3)) and without ``w^4`` for the strokes.
    """
    speed_kmh, speed, conicity, f_min, f_max, f = _prepare(
        model, speed_kmh, conicity, track, f_min, f_max, n_freq, crosslevel_quantity)
    S_a, S_c = track_temporal_psd(f, speed, track, crosslevel_quantity)
    H_a, H_c = transfer_functions(model, speed, conicity, f)
    w4 = (2.0 * np.pi * f) ** 4
    rows_acc, rows_st = acceleration_rows(model), stroke_rows(model)
    acc = w4 * (np.abs(H_a @ rows_acc.T) ** 2 * S_a[:, None] + np.abs(H_c @ rows_acc.T) ** 2 * S_c[:, None]).T
    st = (np.abs(H_a @ rows_st.T) ** 2 * S_a[:, None] + np.abs(H_c @ rows_st.T) ** 2 * S_c[:, None]).T
    return _summarise(model, speed_kmh, conicity, track, crosslevel_quantity, f_min, f_max, f, acc, st,
                      H_a, H_c, "batched")


def _thesis_delay_matrix(w, t1, t2, t3, t4):
    """The matrix s-bar(w) of Li, thesis, Eq. (2-42), exactly as printed (8x8)."""
    e = lambda t: np.exp(-1j * w * t)  # noqa: E731
    # wheelset-by-wheelset delay pattern of the printed matrix (rows i, columns j)
    D4 = np.array([
        [1.0, e(t1), e(t2), e(t3)],
        [np.conj(e(t1)), 1.0, e(t4), e(t2)],
        [np.conj(e(t2)), np.conj(e(t4)), 1.0, e(t1)],
        [np.conj(e(t3)), np.conj(e(t2)), np.conj(e(t1)), 1.0],
    ], dtype=complex)
    S = np.zeros((8, 8), dtype=complex)
    S[0::2, 0::2] = D4   # alignment-alignment
    S[1::2, 1::2] = D4   # cross-level - cross-level
    return S


def ride_response_naive(model, speed_kmh: float, conicity: float, track: str = "thesis", f_min: float = 0.1,
                        f_max: float = 100.0, n_freq: int = 2000, *,
                        crosslevel_quantity: str = "half_difference",
                        delay_convention: str = "fourier") -> RideResult:
    """The thesis's way: per-frequency loop, explicit inverse, 8x8 input matrix (reference only).

    Li, thesis, Eq. (2-39)-(2-52): ``H(w) = P(w)^-1 A`` (17x8, explicit inverse
    at every frequency), ``S_x = s-bar(w) diag(s_x)`` (Eq. (2-42),
    ``s_x = (S_a, S_c, S_a, S_c, ...)``) and ``S_q = H S_x H^H``; the outputs
    follow from ``c S_q c^H``.  Same parameters, returns and errors as
    :func:`ride_response`, to which it agrees to round-off; it exists as the
    benchmark baseline and an independent check of the rank-one reduction.

    Parameters
    ----------
    delay_convention : {"fourier", "as-printed"}
        ``"fourier"`` (default, correct): with ``q = Q exp(i w t)`` and
        ``u_j(t) = u_1(t - tau_j)``, ``E[U_i U_j^*] = S exp(-i w (tau_i - tau_j))``,
        i.e. the complex conjugate (transpose) of the printed s-bar.
        ``"as-printed"``: the matrix exactly as printed in Eq. (2-42), which
        amounts to running the vehicle backwards over the track; kept only to
        quantify what the printed sign would do.
    """
    if delay_convention not in ("fourier", "as-printed"):
        raise ParameterError(f"delay_convention must be 'fourier' or 'as-printed', got {delay_convention!r}")
    speed_kmh, speed, conicity, f_min, f_max, f = _prepare(
        model, speed_kmh, conicity, track, f_min, f_max, n_freq, crosslevel_quantity)
    p = model.params
    t1, t2, t3, t4 = 2 * p.a / speed, 2 * p.l0 / speed, (2 * p.l0 + 2 * p.a) / speed, (2 * p.l0 - 2 * p.a) / speed
    K, D, B = _dynamic_matrices(model, speed, conicity)
    S_a, S_c = track_temporal_psd(f, speed, track, crosslevel_quantity)
    rows_acc, rows_st = acceleration_rows(model), stroke_rows(model)
    rows = np.vstack((rows_acc, rows_st))
    out = np.empty((rows.shape[0], f.size))
    H_a = np.empty((f.size, N_DOF), dtype=complex)
    H_c = np.empty((f.size, N_DOF), dtype=complex)
    for k, fk in enumerate(f):
        w = 2.0 * np.pi * fk
        P = K - w ** 2 * model.M + 1j * w * D
        H = np.linalg.inv(P) @ B                                   # (17, 8)
        sbar = _thesis_delay_matrix(w, t1, t2, t3, t4)
        if delay_convention == "fourier":
            sbar = sbar.conj()
        s_x = np.tile([S_a[k], S_c[k]], 4)
        Sx = sbar * s_x[None, :]                                    # Eq. (2-42)
        Sq = H @ Sx @ H.conj().T                                    # Eq. (2-51)
        # a Hermitian form: real and >= 0 up to round-off (clip the -1e-31s)
        out[:, k] = np.maximum(np.einsum("ij,jk,ik->i", rows, Sq, rows.conj()).real, 0.0)
        e = sbar[0, 0::2]                                           # delays seen from wheelset 1
        H_a[k] = H[:, 0::2] @ e.conj()
        H_c[k] = H[:, 1::2] @ e.conj()
    w4 = (2.0 * np.pi * f) ** 4
    acc = out[:len(POINTS)] * w4
    st = out[len(POINTS):]
    return _summarise(model, speed_kmh, conicity, track, crosslevel_quantity, f_min, f_max, f, acc, st,
                      H_a, H_c, "naive")


# --------------------------------------------------------------------------
# time domain
# --------------------------------------------------------------------------
def periodic_irregularity_field(track: str, speed: float, period: float, f_min: float, f_max: float,
                                seed=0, crosslevel_quantity: str = "half_difference"):
    """Deterministic-amplitude, random-phase irregularities that repeat every ``period`` seconds.

    Spatial frequencies ``n_k = k / (v T)`` [cycles/m] (temporal harmonics
    ``k/T`` [Hz]) for every integer k with ``f_min <= k/T <= f_max``;
    amplitudes ``a_k = sqrt(2 S(n_k) dn w_k)`` with ``dn = 1/(v T)`` and the
    trapezoid weights ``w_k`` (1/2 at the first and last harmonic), phases
    uniform in [0, 2 pi) from ``numpy.random.default_rng`` with
    ``SeedSequence(seed, spawn_key=(0,))`` (alignment) and ``spawn_key=(1,)``
    (cross-level).  Over one period the mean square of any linear response is
    ``sum_k a_k^2 |G(f_k)|^2 / 2`` exactly, whatever the phases: the trapezoid
    rule of ``int S |G|^2 df`` on a grid of spacing 1/T.

    Parameters
    ----------
    track : str
        Irregularity source.
    speed : float
        Forward speed v [m/s].
    period : float
        Period T [s] (the spatial period is v T [m]).
    f_min, f_max : float
        Temporal band [Hz]; the spatial band is [f_min/v, f_max/v] cycles/m.
    seed : int
        Seed.
    crosslevel_quantity : str
        See :func:`track_fmu.irregularities.crosslevel_psd`.

    Returns
    -------
    track_fmu.irregularities.IrregularityField
        Two :class:`~track_fmu.irregularities.SpectralSeries` (y_a, z_c [m] of s [m]).
    """
    speed = _positive("speed", speed, "m/s")
    period = _positive("period", period, "s")
    f_min, f_max = _check_band(f_min, f_max)
    k = np.arange(math.ceil(f_min * period - 1e-9), math.floor(f_max * period + 1e-9) + 1)
    k = k[k >= 1]
    if k.size < 2:
        raise ParameterError(f"period {period!r} s holds fewer than two harmonics in "
                             f"[{f_min}, {f_max}] Hz: make it longer than {2 / (f_max - f_min):.3g} s")
    dn = 1.0 / (speed * period)
    n = k * dn
    wts = np.ones(k.size)
    wts[0] = wts[-1] = 0.5
    series = []
    for key, psd in ((0, lambda x: _irr.alignment_psd(x, track)),
                     (1, lambda x: _irr.crosslevel_psd(x, track, crosslevel_quantity))):
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(key,)))
        phases = rng.uniform(0.0, 2.0 * np.pi, k.size)
        amps = np.sqrt(2.0 * np.asarray(psd(n), dtype=float) * dn * wts)
        for arr in (n, amps, phases):
            arr.setflags(write=False)
        series.append(_irr.SpectralSeries(n.copy(), amps, phases))
    return _irr.IrregularityField(series[0], series[1], track, seed, (f_min / speed, f_max / speed))


def _harmonic_samples(series, s0, ds, n_pts, spatial_period):
    """Exact cosine sum of a harmonic SpectralSeries at s0 + m ds, m = 0..n_pts-1 (one FFT).

    Requires ``n_k = k / L`` and ``ds = L / n_pts`` with every k < n_pts / 2;
    then ``u(s0 + m ds) = Re sum_k a_k e^{i(2 pi n_k s0 + theta_k)} e^{2 pi i k m / n_pts}``.
    """
    k = np.rint(series.frequencies * spatial_period).astype(int)
    coef = np.zeros(n_pts, dtype=complex)
    np.add.at(coef, k, series.amplitudes * np.exp(1j * (2.0 * np.pi * series.frequencies * s0 + series.phases)))
    return (np.fft.ifft(coef) * n_pts).real


@dataclass(frozen=True, eq=False)
class RideTimeHistory:
    """Time histories of a ride simulation.

    Attributes
    ----------
    t : ndarray (n,)
        Time [s], ``t = m dt`` (m = 0 .. n-1).
    dt : float
        Step [s].
    speed_kmh, conicity : float
        Speed [km/h] and conicity [-].
    track : str
        Irregularity source.
    f_min, f_max : float
        Temporal band of the synthesis [Hz] (spatial band f/v cycles/m).
    periodic : bool
        True when the record is exactly one period of the periodic steady
        state (internal periodic synthesis); False for a simulation from rest.
    acceleration : dict of ndarray
        Lateral acceleration at A..E [m/s^2].
    stroke : dict of ndarray
        PS1, PS4, SS_leading, SS_trailing [m].
    alignment, crosslevel : ndarray (4, n)
        Track input y_a, z_c at wheelsets 1..4 [m].
    q : ndarray (n, 17)
        Coordinates [m, rad].
    track_field : IrregularityField
        The irregularities that drove the simulation.
    """

    t: np.ndarray
    dt: float
    speed_kmh: float
    conicity: float
    track: str
    f_min: float
    f_max: float
    periodic: bool
    acceleration: dict
    stroke: dict
    alignment: np.ndarray = field(repr=False)
    crosslevel: np.ndarray = field(repr=False)
    q: np.ndarray = field(repr=False)
    track_field: object = field(repr=False, default=None)

    def rms_mg(self) -> dict:
        """Unweighted rms of the accelerations about zero [mg] (point -> value)."""
        return {p: float(np.sqrt(np.mean(a ** 2))) / MG for p, a in self.acceleration.items()}

    def stroke_rms_mm(self) -> dict:
        """Unweighted stroke rms about zero [mm]."""
        return {s: float(np.sqrt(np.mean(x ** 2))) * 1e3 for s, x in self.stroke.items()}

    def weighted_rms_mg(self, settle: float = 5.0) -> dict:
        """W_d-weighted rms [mg] with :func:`bogie.analysis.comfort.apply_wd` (causal digital filter).

        Periodic records are filtered over two periods and the second is kept
        (the filter's start-up transient has died out); otherwise the first
        ``settle`` seconds [s] of the filtered signal are discarded.
        """
        fs = 1.0 / self.dt
        lowpass = fs > 2.0 * comfort.WD_F2
        out = {}
        for p, a in self.acceleration.items():
            if self.periodic:
                aw = comfort.apply_wd(np.tile(a, 2), fs, include_lowpass=lowpass)[a.size:]
            else:
                aw = comfort.apply_wd(a, fs, include_lowpass=lowpass)[int(round(settle / self.dt)):]
            out[p] = float(np.sqrt(np.mean(aw ** 2))) / MG
        return out


def simulate_ride_time_domain(model, speed_kmh: float, conicity: float, track: str = "thesis", seed=0,
                              duration: float = 200.0, dt: float = 2e-3, *, f_min: float = 0.1,
                              f_max: float = 100.0, crosslevel_quantity: str = "half_difference",
                              field=None, warmup: float = 30.0) -> RideTimeHistory:
    """Time-domain ride simulation of the same linear model on synthesised irregularities.

    Parameters
    ----------
    model : VehicleModel
    speed_kmh : float
        Forward speed [km/h], finite, > 0.
    conicity : float
        Equivalent conicity [-], finite, > 0.
    track : str
        Irregularity source (ignored when ``field`` is given, except for labelling).
    seed : int
        Seed of the random phases (internal synthesis).
    duration : float
        Length of the returned record [s]; with the internal synthesis also
        the period of the irregularities (harmonic spacing 1/duration Hz).
    dt : float
        Time step [s]; must resolve f_max (``f_max < 1/(2 dt)``).  The FOH
        treats the input as linear between samples, which attenuates a
        component of frequency f by about ``(pi f dt)^2 / 3`` (1.3e-3 at
        10 Hz with the default 2 ms).
    f_min, f_max : float
        Temporal band [Hz]; the irregularities are synthesised over the spatial
        band [f_min/v, f_max/v] cycles/m, as in :func:`ride_response`.
    crosslevel_quantity : str
        See :func:`track_fmu.irregularities.crosslevel_psd`.
    field : IrregularityField, optional
        Drive with these irregularities instead (any object with vectorised
        ``alignment(s)`` and ``crosslevel(s)`` [m] of s [m]); the simulation
        then starts from rest ``warmup`` seconds before t = 0 and that part is
        discarded.
    warmup : float
        Discarded start-up [s] when ``field`` is given.

    Returns
    -------
    RideTimeHistory

    Raises
    ------
    ParameterError
        Bad speed, conicity, duration, dt, band.
    bogie_core.errors.ParameterError
        Unknown track source.
    InstabilityError
        The vehicle is unstable (no stationary response).

    Notes
    -----
    Internal synthesis (default): :func:`periodic_irregularity_field` with
    period T = duration, evaluated at each wheelset's position
    ``s_j(t) = v t + x_wj`` (exact cosine sums, one FFT per channel and
    wheelset).  The state is stepped with the exact FOH discretisation
    ``x[m+1] = Phi x[m] + Gamma0 u[m] + Gamma1 (u[m+1] - u[m])`` of
    ``x' = A x + B_u u`` (Li, thesis, Eq. (4-4)); as the input is periodic,
    the returned record is the exact periodic steady state of that recursion,
    obtained from ``x0 = (I - Phi^N)^-1 x_N`` with x_N the end state of a pass
    from rest (no transient to discard).  Accelerations are algebraic in the
    state and the input: ``q'' = M^-1 (B u - D q' - K q)``.
    """
    speed_kmh = _positive("speed_kmh", speed_kmh, "km/h")
    conicity = _positive("conicity", conicity, "-")
    duration = _positive("duration", duration, "s")
    dt = _positive("dt", dt, "s")
    f_min, f_max = _check_band(f_min, f_max)
    if not f_max < 0.5 / dt:
        raise ParameterError(f"dt = {dt!r} s does not resolve f_max = {f_max!r} Hz (need f_max < 1/(2 dt))")
    if field is None:
        _check_track(track, crosslevel_quantity)
    warmup = float(warmup) if field is not None else 0.0
    if field is not None and not (math.isfinite(warmup) and warmup >= 0):
        raise ParameterError(f"warmup must be a finite number >= 0 [s], got {warmup!r}")
    speed = speed_kmh * KMH
    A, _ = _check_stable(model, speed, conicity)

    params = model.params
    bodies = make_bodies(params)
    x_w = np.array([bodies[w].x for w in _WHEELSETS])
    n_rec = int(round(duration / dt))
    if n_rec < 4:
        raise ParameterError(f"duration {duration!r} s is less than 4 steps of dt = {dt!r} s")
    n_warm = int(round(warmup / dt))
    periodic = field is None
    m = np.arange(n_rec + n_warm) - n_warm
    t_all = m * dt                                             # t = m dt, never summed
    if periodic:
        period = n_rec * dt
        field = periodic_irregularity_field(track, speed, period, f_min, f_max, seed, crosslevel_quantity)
        L = speed * period
        ali = np.array([_harmonic_samples(field.alignment, xj, speed * dt, n_rec, L) for xj in x_w])
        cro = np.array([_harmonic_samples(field.crosslevel, xj, speed * dt, n_rec, L) for xj in x_w])
    else:
        s = speed * t_all[None, :] + x_w[:, None]
        ali = np.asarray(field.alignment(s), dtype=float)
        cro = np.asarray(field.crosslevel(s), dtype=float)
    U = np.empty((t_all.size, 8))
    U[:, 0::2] = ali.T
    U[:, 1::2] = cro.T

    B_irr = irregularity_input_matrix(params, conicity)
    Bu = force_input_matrix(model) @ B_irr                      # (34, 8)
    Phi, G0, G1 = discretise_foh(A, Bu, dt)
    U_next = np.roll(U, -1, axis=0) if periodic else np.vstack((U[1:], U[-1:]))
    W = U @ (G0 - G1).T + U_next @ G1.T                         # input term of step m -> m+1
    n_tot = t_all.size
    X = np.empty((n_tot, 2 * N_DOF))

    def run(x0):
        x = x0.copy()
        for i in range(n_tot):
            X[i] = x
            x = Phi @ x + W[i]
        return x

    x_end = run(np.zeros(2 * N_DOF))
    if periodic:
        # periodic steady state: x0 = Phi^N x0 + x_end(from rest)
        PhiN = np.linalg.matrix_power(Phi, n_tot)
        x0 = np.linalg.solve(np.eye(2 * N_DOF) - PhiN, x_end)
        run(x0)
    X = X[n_warm:]
    U = U[n_warm:]
    t = t_all[n_warm:]

    Minv = 1.0 / np.diag(model.M)
    qdd = X @ A[N_DOF:, :].T + U @ (Minv[:, None] * B_irr).T
    q = X[:, :N_DOF]
    acc = qdd @ acceleration_rows(model).T
    st = q @ stroke_rows(model).T
    return RideTimeHistory(
        t=_readonly(t), dt=dt, speed_kmh=speed_kmh, conicity=conicity, track=track, f_min=f_min,
        f_max=f_max, periodic=periodic,
        acceleration={p: _readonly(acc[:, i]) for i, p in enumerate(POINTS)},
        stroke={s_: _readonly(st[:, i]) for i, s_ in enumerate(STROKES)},
        alignment=_readonly(ali[:, n_warm:] if not periodic else ali),
        crosslevel=_readonly(cro[:, n_warm:] if not periodic else cro),
        q=_readonly(q), track_field=field,
    )
