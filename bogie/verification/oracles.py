"""Test oracles: slow or independent reference computations used only by the tests and the benchmarks.

- :func:`ride_response_naive`: the thesis's own per-frequency formulation of the ride response
  (explicit inverse, full 17x8 transfer matrix, 8x8 input spectral matrix of Eq. (2-42)); the
  reference of :func:`bogie.analysis.ride.ride_response` and its benchmark baseline.
- :func:`simulate_ride_time_domain` (with :func:`periodic_irregularity_field`): an independent check
  of the frequency-domain ride. The SAME linear model is driven by irregularities synthesised along
  the distance s from the same spatial PSDs over the same band ``[f_min/v, f_max/v]`` cycles/m,
  evaluated at each wheelset's own position ``s_j(t) = v t + x_wj`` (so the delays come from the
  geometry, not from tau_j), and stepped with the exact first-order-hold discretisation
  (:func:`vehicle_fmu.state_space.discretise_foh`; the creep damping makes the system stiff, so no
  explicit small-step scheme). Accelerations are algebraic in the state and the input
  (``q'' = M^-1 (B u - D q' - K q)``), not differentiated.
- :func:`critical_speed_fixed_scan`: the naive fixed-step critical-speed scan.

SI in and out, like :mod:`bogie.analysis` (speeds [m/s], accelerations [m/s^2], strokes [m]).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from bogie.analysis import comfort
from bogie.analysis.ride import (
    POINTS,
    STROKES,
    RideResult,
    acceleration_rows,
    check_band,
    check_stable,
    check_track,
    dynamic_matrices,
    positive,
    prepare,
    readonly,
    stroke_rows,
    summarise,
    track_temporal_psd,
)
from bogie.analysis.stability import STABILITY_TOLERANCE
from bogie.units import KMH
from bogie_core.errors import ParameterError
from bogie_core.names import WHEELSETS
from track_fmu import irregularities as _irr
from vehicle_fmu.assembly import irregularity_input_matrix
from vehicle_fmu.state_space import discretise_foh, force_input_matrix, state_matrices
from vehicle_fmu.topology import N_DOF, make_bodies

__all__ = ["ride_response_naive", "periodic_irregularity_field", "RideTimeHistory", "simulate_ride_time_domain",
           "critical_speed_fixed_scan"]


def critical_speed_fixed_scan(model, conicity: float, vmax: float = 540.0 * KMH, step: float = 1.0 * KMH):
    """Naive baseline of :func:`bogie.analysis.stability.critical_speed`: the first unstable speed [m/s] of a
    fixed scan step, 2 step, ... (default 1 km/h), one eigenproblem per call; None when stable up to ``vmax``.

    The test reference and the benchmark baseline of the bracketing and bisection.
    """
    n = 1
    while n * step <= vmax:
        v = n * step  # n * step, never summed
        A = state_matrices(model, [v], conicity)[0]
        if np.linalg.eigvals(A).real.max() > STABILITY_TOLERANCE:
            return v
        n += 1
    return None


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


def ride_response_naive(model, speed: float, conicity: float, track: str = "thesis", f_min: float = 0.1,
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
    speed, conicity, f_min, f_max, f = prepare(
        model, speed, conicity, track, f_min, f_max, n_freq, crosslevel_quantity)
    p = model.params
    t1, t2, t3, t4 = 2 * p.a / speed, 2 * p.l0 / speed, (2 * p.l0 + 2 * p.a) / speed, (2 * p.l0 - 2 * p.a) / speed
    K, D, B = dynamic_matrices(model, speed, conicity)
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
    return summarise(model, speed, conicity, track, crosslevel_quantity, f_min, f_max, f, acc, st,
                      H_a, H_c, "naive")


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
    speed = positive("speed", speed, "m/s")
    period = positive("period", period, "s")
    f_min, f_max = check_band(f_min, f_max)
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
    speed, conicity : float
        Speed [m/s] and conicity [-].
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
    speed: float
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

    def rms(self) -> dict:
        """Unweighted rms of the accelerations about zero [m/s^2] (point -> value)."""
        return {p: float(np.sqrt(np.mean(a ** 2))) for p, a in self.acceleration.items()}

    def stroke_rms(self) -> dict:
        """Unweighted stroke rms about zero [m]."""
        return {s: float(np.sqrt(np.mean(x ** 2))) for s, x in self.stroke.items()}

    def weighted_rms(self, settle: float = 5.0) -> dict:
        """W_d-weighted rms [m/s^2] with :func:`bogie.analysis.comfort.apply_wd` (causal digital filter).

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
            out[p] = float(np.sqrt(np.mean(aw ** 2)))
        return out


def simulate_ride_time_domain(model, speed: float, conicity: float, track: str = "thesis", seed=0,
                              duration: float = 200.0, dt: float = 2e-3, *, f_min: float = 0.1,
                              f_max: float = 100.0, crosslevel_quantity: str = "half_difference",
                              field=None, warmup: float = 30.0) -> RideTimeHistory:
    """Time-domain ride simulation of the same linear model on synthesised irregularities.

    Parameters
    ----------
    model : VehicleModel
    speed : float
        Forward speed [m/s], finite, > 0.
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
    speed = positive("speed", speed, "m/s")
    conicity = positive("conicity", conicity, "-")
    duration = positive("duration", duration, "s")
    dt = positive("dt", dt, "s")
    f_min, f_max = check_band(f_min, f_max)
    if not f_max < 0.5 / dt:
        raise ParameterError(f"dt = {dt!r} s does not resolve f_max = {f_max!r} Hz (need f_max < 1/(2 dt))")
    if field is None:
        check_track(track, crosslevel_quantity)
    warmup = float(warmup) if field is not None else 0.0
    if field is not None and not (math.isfinite(warmup) and warmup >= 0):
        raise ParameterError(f"warmup must be a finite number >= 0 [s], got {warmup!r}")
    A, _ = check_stable(model, speed, conicity)

    params = model.params
    bodies = make_bodies(params)
    x_w = np.array([bodies[w].x for w in WHEELSETS])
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
        t=readonly(t), dt=dt, speed=speed, conicity=conicity, track=track, f_min=f_min,
        f_max=f_max, periodic=periodic,
        acceleration={p: readonly(acc[:, i]) for i, p in enumerate(POINTS)},
        stroke={s_: readonly(st[:, i]) for i, s_ in enumerate(STROKES)},
        alignment=readonly(ali[:, n_warm:] if not periodic else ali),
        crosslevel=readonly(cro[:, n_warm:] if not periodic else cro),
        q=readonly(q), track_field=field,
    )
