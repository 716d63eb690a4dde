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
The thesis's way (per-frequency loop, explicit inverse, full 17x8 transfer
matrix, 8x8 input spectral matrix) is the test oracle
:func:`bogie.verification.oracles.ride_response_naive`.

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
both in m/s^2; unweighted rms over the analysed band [m/s^2];
stroke rms [m]; band proportions Eq. (5-16) and their means Eq. (5-17)
(:mod:`bogie.analysis.comfort`).

The independent time-domain check of all of the above (the same linear model
driven by irregularities synthesised from the same spatial PSDs) is the test
oracle :func:`bogie.verification.oracles.simulate_ride_time_domain`.

Units: SI in and out (speed [m/s], accelerations [m/s^2], strokes [m]);
:meth:`RideResult.to_dict` is the report form in km/h, mg and mm.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from bogie.analysis import comfort
from bogie.units import KMH, MG, MM
from bogie_core.errors import InstabilityError, ParameterError
from bogie_core.names import FLOOR_POINTS, WHEELSETS
from track_fmu import irregularities as _irr
from vehicle_fmu.assembly import irregularity_input_matrix
from vehicle_fmu.state_space import state_matrix
from vehicle_fmu.topology import DOF_INDEX, N_DOF, make_bodies

__all__ = [
    "POINTS", "STROKES", "STROKE_ELEMENTS", "RideResult", "point_positions", "acceleration_rows", "stroke_rows",
    "wheelset_delays", "track_temporal_psd", "transfer_functions", "ride_response",
]

#: Carbody points of Li, thesis, Fig. 5.2 (front end, leading pivot, centre, trailing pivot, tail end).
POINTS = FLOOR_POINTS
#: Stroke outputs (Li, thesis, Eq. (5-4), (5-5)).
STROKES = ("PS1", "PS4", "SS_leading", "SS_trailing")
#: Model element whose deformation is each stroke.
STROKE_ELEMENTS = {
    "PS1": "primary_lateral_w1",
    "PS4": "primary_lateral_w4",
    "SS_leading": "secondary_lateral_TL",
    "SS_trailing": "secondary_lateral_TR",
}
_STABILITY_TOL = 1e-9  # [1/s]


# --------------------------------------------------------------------------
# validation and geometry
# --------------------------------------------------------------------------
def positive(name, value, unit):
    """Return ``value`` as float, or raise ParameterError naming it."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a finite number > 0 [{unit}], got {value!r}") from None
    if isinstance(value, bool) or not math.isfinite(x) or not x > 0:
        raise ParameterError(f"{name} must be a finite number > 0 [{unit}], got {value!r}")
    return x


def check_band(f_min, f_max):
    f_min = positive("f_min", f_min, "Hz")
    f_max = positive("f_max", f_max, "Hz")
    if not f_max > f_min:
        raise ParameterError(f"f_max must exceed f_min, got f_min={f_min!r} Hz, f_max={f_max!r} Hz")
    return f_min, f_max


def check_track(track, crosslevel_quantity):
    """Validate the source by asking the irregularity module (its own error on failure)."""
    _irr.alignment_psd(1.0, track)
    _irr.crosslevel_psd(1.0, track, crosslevel_quantity)


def check_stable(model, speed, conicity):
    A = state_matrix(model, speed, conicity)
    ev = np.linalg.eigvals(A)
    worst = float(ev.real.max())
    if worst > _STABILITY_TOL:
        raise InstabilityError(
            f"the vehicle is unstable at {speed:g} m/s ({speed / KMH:g} km/h), conicity {conicity:g} "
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
    speed = positive("speed", speed, "m/s")
    bodies = make_bodies(params)
    x = np.array([bodies[w].x for w in WHEELSETS])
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


def dynamic_matrices(model, speed, conicity):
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
    speed = positive("speed", speed, "m/s")
    conicity = positive("conicity", conicity, "-")
    f = np.asarray(f, dtype=float)
    w = 2.0 * np.pi * f
    K, D, B = dynamic_matrices(model, speed, conicity)
    tau = wheelset_delays(model.params, speed)
    phase = np.exp(-1j * np.outer(w, tau))                     # (n, 4)
    rhs = np.stack((phase @ B[:, 0::2].T, phase @ B[:, 1::2].T), axis=-1)  # (n, 17, 2)
    P = K[None] - (w ** 2)[:, None, None] * model.M[None] + (1j * w)[:, None, None] * D[None]
    H = np.linalg.solve(P, rhs)
    return H[..., 0], H[..., 1]


# --------------------------------------------------------------------------
# results
# --------------------------------------------------------------------------
def readonly(a):
    a = np.array(a)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class RideResult:
    """Frequency-domain ride response (Li, thesis, §5.1, §5.3.1).

    Attributes
    ----------
    speed : float
        Forward speed [m/s].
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
        ``"batched"`` (:func:`ride_response`) or ``"naive"`` (:func:`bogie.verification.oracles.ride_response_naive`).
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
    weighted_rms : dict
        Eq. (5-7) weighted rms at A..E [m/s^2], one-third-octave bands 0.1-100 Hz
        with the W_i of Table 5.1.
    weighted_rms_continuous : dict
        Same with the continuous ISO 2631-1 W_d filter [m/s^2].
    rms : dict
        Unweighted rms at A..E over [f_min, f_max] [m/s^2].
    stroke_rms : dict
        Unweighted stroke rms over [f_min, f_max] [m].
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

    speed: float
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
    weighted_rms: dict
    weighted_rms_continuous: dict
    rms: dict
    stroke_rms: dict
    band_proportions: dict
    mean_band_ratios: np.ndarray
    mean_band_ratios_ACE: np.ndarray
    H_alignment: np.ndarray = field(repr=False)
    H_crosslevel: np.ndarray = field(repr=False)

    def to_dict(self, include_spectra: bool = False) -> dict:
        """The report form (CLI JSON): speed in km/h (and m/s), accelerations in mg, strokes in mm.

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
            "speed_kmh": float(self.speed / KMH),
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
            "weighted_rms_mg": {k: float(v / MG) for k, v in self.weighted_rms.items()},
            "weighted_rms_continuous_mg": {k: float(v / MG) for k, v in self.weighted_rms_continuous.items()},
            "rms_mg": {k: float(v / MG) for k, v in self.rms.items()},
            "stroke_rms_mm": {k: float(v / MM) for k, v in self.stroke_rms.items()},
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


def summarise(model, speed, conicity, track, quantity, f_min, f_max, f, acc_psd, stroke_psd,
               H_a, H_c, method):
    """Build a RideResult from the PSDs (shared by :func:`ride_response` and the naive oracle)."""
    acc = {p: readonly(acc_psd[i]) for i, p in enumerate(POINTS)}
    strokes = {s: readonly(stroke_psd[i]) for i, s in enumerate(STROKES)}
    w_rms = {p: comfort.weighted_rms_third_octave(f, acc[p]) for p in POINTS}
    w_cont = {p: comfort.weighted_rms_continuous(f, acc[p]) for p in POINTS}
    rms = {p: float(np.sqrt(np.trapezoid(acc[p], f))) for p in POINTS}
    s_rms = {s: float(np.sqrt(np.trapezoid(strokes[s], f))) for s in STROKES}
    props = {p: readonly(_proportions(f, acc[p])) for p in POINTS}
    mean_abc = readonly(np.mean([props[p] for p in ("A", "B", "C")], axis=0))
    mean_ace = readonly(np.mean([props[p] for p in ("A", "C", "E")], axis=0))
    return RideResult(
        speed=float(speed), conicity=float(conicity), track=track, crosslevel_quantity=quantity,
        f_min=float(f_min), f_max=float(f_max), n_freq=int(f.size), method=method, f=readonly(f),
        point_x=point_positions(model.params), h0=float(model.params.h0), acceleration_psd=acc,
        stroke_psd=strokes, weighted_rms=w_rms, weighted_rms_continuous=w_cont, rms=rms,
        stroke_rms=s_rms, band_proportions=props, mean_band_ratios=mean_abc,
        mean_band_ratios_ACE=mean_ace, H_alignment=readonly(H_a), H_crosslevel=readonly(H_c),
    )


def prepare(model, speed, conicity, track, f_min, f_max, n_freq, crosslevel_quantity):
    """Checked inputs of a frequency-domain ride analysis: (speed, conicity, f_min, f_max, f grid)."""
    speed = positive("speed", speed, "m/s")
    conicity = positive("conicity", conicity, "-")
    f_min, f_max = check_band(f_min, f_max)
    if isinstance(n_freq, bool) or not isinstance(n_freq, (int, np.integer)) or n_freq < 2:
        raise ParameterError(f"n_freq must be an integer >= 2, got {n_freq!r}")
    check_track(track, crosslevel_quantity)
    check_stable(model, speed, conicity)
    f = np.geomspace(f_min, f_max, int(n_freq))
    return speed, conicity, f_min, f_max, f


def ride_response(model, speed: float, conicity: float, track: str = "thesis", f_min: float = 0.1,
                  f_max: float = 100.0, n_freq: int = 2000, *,
                  crosslevel_quantity: str = "half_difference") -> RideResult:
    """Frequency-domain lateral ride response (Li, thesis, §2.7, Eq. (5-1)-(5-7), (5-16), (5-17)).

    Parameters
    ----------
    model : VehicleModel
        From :func:`vehicle_fmu.assembly.build_vehicle`.
    speed : float
        Forward speed [m/s], finite, > 0.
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
    speed, conicity, f_min, f_max, f = prepare(
        model, speed, conicity, track, f_min, f_max, n_freq, crosslevel_quantity)
    S_a, S_c = track_temporal_psd(f, speed, track, crosslevel_quantity)
    H_a, H_c = transfer_functions(model, speed, conicity, f)
    w4 = (2.0 * np.pi * f) ** 4
    rows_acc, rows_st = acceleration_rows(model), stroke_rows(model)
    acc = w4 * (np.abs(H_a @ rows_acc.T) ** 2 * S_a[:, None] + np.abs(H_c @ rows_acc.T) ** 2 * S_c[:, None]).T
    st = (np.abs(H_a @ rows_st.T) ** 2 * S_a[:, None] + np.abs(H_c @ rows_st.T) ** 2 * S_c[:, None]).T
    return summarise(model, speed, conicity, track, crosslevel_quantity, f_min, f_max, f, acc, st,
                      H_a, H_c, "batched")
