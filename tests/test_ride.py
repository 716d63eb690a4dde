"""Tests of bogie.analysis.ride: frequency-domain ride response (Li, thesis, §2.7, §5.1,
§5.3.1) verified against an independent time-domain simulation of the same
linear model, against the thesis's own per-frequency formulation, and against
analytic limits."""

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

try:
    from bogie.analysis import ride
except ImportError:  # pytest run from outside the project root
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from bogie.analysis import ride

from bogie.analysis import comfort
from bogie.analysis.ride import (
    POINTS,
    STROKES,
    ride_response,
    transfer_functions,
    wheelset_delays,
)
from bogie.units import KMH
from bogie.verification.oracles import ride_response_naive, simulate_ride_time_domain
from bogie_core.errors import InstabilityError, ParameterError
from track_fmu.irregularities import IrregularityField
from vehicle_fmu.assembly import build_vehicle
from vehicle_fmu.parameters import vehicle_parameters
from vehicle_fmu.topology import DOF_INDEX, DOF_NAMES, make_bodies

SPEED_KMH = 200.0
CONICITY = 0.1
V = SPEED_KMH * KMH

# Li, thesis, §5.3: Model I Set 2 with the secondary yaw damping 1e6 N m s/rad.
MODEL_1 = build_vehicle(vehicle_parameters("model-1-set-2", {"c_spsi": 1e6}))


@pytest.fixture(scope="module")
def fd():
    return ride_response(MODEL_1, V, CONICITY)


@pytest.fixture(scope="module")
def td_periodic():
    # 200 s at 2 ms: 100 000 FOH steps (two passes), about 1 s.
    return simulate_ride_time_domain(MODEL_1, V, CONICITY, seed=1, duration=200.0, dt=2e-3)


def _rel(a, b):
    return abs(a / b - 1.0)


# --------------------------------------------------------------------------
# (a) frequency domain vs time domain
# --------------------------------------------------------------------------
# Tolerance budget of the periodic comparison (test_time_domain_periodic_*):
#
# * statistics: none.  The internal synthesis has deterministic amplitudes,
#   random phases and frequencies on the harmonics k/T of the record length T.
#   Over exactly one period the cross terms of two distinct harmonics average
#   to exactly zero (also for the discrete sample mean: all harmonics lie
#   below fs/2, so k +- l is never a multiple of N), so the sample mean square
#   of any output is sum_k a_k^2 |G(f_k)|^2 / 2 for EVERY phase draw: the
#   sample variance has converged completely, not just statistically.  The
#   record is the exact periodic steady state (no transient).
# * quadrature: that sum is the trapezoid rule of int S |G|^2 df on the
#   1/T = 5 mHz grid, the frequency domain uses the trapezoid rule on 2000
#   log-spaced points; the narrowest response peak (2.1 Hz, zeta = 0.13) is
#   0.55 Hz wide, and the steep track spectrum at the 0.1 Hz end is resolved
#   by both; test_quadrature_budget bounds this part below 0.6 %.
# * FOH: the input is treated as linear between samples, which attenuates a
#   component at f by about (pi f dt)^2/3: 1.3e-5 at 1 Hz, 1.3e-3 at 10 Hz.
# * the digital W_d filter (bilinear, prewarped) is within 0.13 % of |W_d|
#   below 10 Hz at 500 Hz sampling (bogie.analysis.comfort).
# Sum < 1 %, so 1.5 % is a safe tolerance that still catches any error of
# a factor (sqrt 2, 2 pi, v, the one-sided convention) or of a delay sign
# (the printed Eq. (2-42) sign changes C by 20 %, see below).
PERIODIC_RTOL = 0.015


def test_time_domain_periodic_unweighted_rms(fd, td_periodic):
    rms = td_periodic.rms()
    for p in POINTS:
        assert _rel(rms[p], fd.rms[p]) < PERIODIC_RTOL, p


def test_time_domain_periodic_wd_weighted_rms(fd, td_periodic):
    w = td_periodic.weighted_rms()
    for p in POINTS:
        assert _rel(w[p], fd.weighted_rms_continuous[p]) < PERIODIC_RTOL, p


def test_time_domain_periodic_strokes(fd, td_periodic):
    s = td_periodic.stroke_rms()
    for k in STROKES:
        assert _rel(s[k], fd.stroke_rms[k]) < PERIODIC_RTOL, k


def test_time_domain_periodic_band_0p5_10hz(fd, td_periodic):
    # Band-limited rms: the record is one period, so its DFT holds exactly the
    # harmonic amplitudes; an ideal 0.5-10 Hz band-pass is a selection of bins.
    n = td_periodic.t.size
    freqs = np.fft.rfftfreq(n, td_periodic.dt)
    sel = (freqs >= 0.5) & (freqs <= 10.0)
    for p in POINTS:
        X = np.fft.rfft(td_periodic.acceleration[p])
        ms = np.sum(2.0 * np.abs(X[sel]) ** 2) / n ** 2
        ref = comfort.band_rms(fd.f, fd.acceleration_psd[p], [(0.5, 10.0)])[0]
        assert _rel(math.sqrt(ms), ref) < PERIODIC_RTOL, p


def test_quadrature_budget(fd):
    # The periodic synthesis integrates on the harmonic grid k/T; evaluate the
    # frequency-domain integrand there to bound the quadrature part of the budget.
    T = 200.0
    fk = np.arange(20, 20001) / T
    H_a, H_c = transfer_functions(MODEL_1, V, CONICITY, fk)
    S_a, S_c = ride.track_temporal_psd(fk, V)
    wts = np.ones(fk.size)
    wts[[0, -1]] = 0.5
    rows = ride.acceleration_rows(MODEL_1)
    for i, p in enumerate(POINTS):
        g = (2 * np.pi * fk) ** 4 * (np.abs(H_a @ rows[i]) ** 2 * S_a + np.abs(H_c @ rows[i]) ** 2 * S_c)
        rms = math.sqrt(np.sum(g * wts) / T)
        assert _rel(rms, fd.rms[p]) < 0.006, p


def test_time_grid_and_geometric_lags(td_periodic):
    t = td_periodic.t
    assert np.array_equal(t, np.arange(t.size) * td_periodic.dt)
    # The inputs are the track (a function of distance) sampled at each
    # wheelset's own position s = v t + x_wj: check against the direct cosine
    # sum of the track_fmu series, and that wheelset j sees wheelset 1's
    # input tau_j = (x_w1 - x_wj)/v later (Li, thesis, Eq. (2-40)).
    x_w = [make_bodies(MODEL_1.params)[w].x for w in ("w1", "w2", "w3", "w4")]
    tau = wheelset_delays(MODEL_1.params, V)
    np.testing.assert_allclose(tau, [0.0, 2.5 / V, 17.5 / V, 20.0 / V], rtol=1e-12)
    idx = np.array([0, 1, 777, 31415, t.size - 1])
    field = td_periodic.track_field
    scale = np.sqrt(field.alignment.variance)
    for j in range(4):
        direct = field.alignment.evaluate_direct(V * t[idx] + x_w[j])
        np.testing.assert_allclose(td_periodic.alignment[j, idx], direct, atol=1e-9 * scale)
        lagged = field.alignment.evaluate_direct(V * (t[idx] - tau[j]) + x_w[0])
        np.testing.assert_allclose(td_periodic.alignment[j, idx], lagged, atol=1e-9 * scale)
        direct_c = field.crosslevel.evaluate_direct(V * t[idx] + x_w[j])
        np.testing.assert_allclose(td_periodic.crosslevel[j, idx], direct_c,
                                   atol=1e-9 * np.sqrt(field.crosslevel.variance))
    # the synthesis covers the same spatial band as the frequency analysis
    n = field.alignment.frequencies
    assert n.min() >= 0.1 / V * (1 - 1e-12) and n.max() <= 100.0 / V * (1 + 1e-12)


def test_time_domain_random_field_statistical(fd):
    """Jittered log-spaced random-phase track of track_fmu, simulated from rest.

    Here the statistics do not vanish: over a record of T seconds the cross
    terms of components closer than ~1/T Hz survive with random sign.  For
    deterministic amplitudes and random phases, in the continuum limit,
    var(MS_T) = sum_{k != l} G_k G_l df^2 sinc^2(pi (f_k - f_l) T)
    ~ int G(f)^2 df / T, so the relative standard deviation of the rms is
    sigma = sqrt(int G^2 df / T) / (2 int G df), with G the one-sided PSD of
    the output (W_d-weighted for weighted rms).  Tolerance: 4 sigma (two-sided
    exceedance probability ~6e-5 per quantity if Gaussian) plus 1 % for the
    deterministic parts (quadrature of the jittered bins, FOH, W_d filter,
    linear interpolation of the 2 cm track table).
    """
    T, warm = 300.0, 20.0
    field = IrregularityField.from_source("thesis", 5, band=(0.1 / V, 100.0 / V), n_components=2000)
    field = field.with_grid(-warm * V - 25.0, T * V + 25.0, 0.02)
    td = simulate_ride_time_domain(MODEL_1, V, CONICITY, duration=T, dt=2e-3, field=field,
                                   warmup=warm)
    assert not td.periodic and td.t[0] == 0.0
    f = fd.f

    def tol(G):
        sigma = math.sqrt(np.trapezoid(G ** 2, f) / T) / (2.0 * np.trapezoid(G, f))
        return 4.0 * sigma + 0.01

    w = td.weighted_rms()
    for p in POINTS:
        G = fd.acceleration_psd[p] * comfort.wd_weighting(f) ** 2
        assert _rel(w[p], fd.weighted_rms_continuous[p]) < tol(G), p
    s = td.stroke_rms()
    for k in STROKES:
        assert _rel(s[k], fd.stroke_rms[k]) < tol(fd.stroke_psd[k]), k


def test_printed_delay_sign_is_refuted_by_time_domain(td_periodic):
    # Eq. (2-42) as printed has exp(-i w t_k) above the diagonal, the
    # conjugate of E[U_i U_j^*] for u_j(t) = u_1(t - tau_j) and q ~ exp(+i w t).
    # The time domain (which never uses tau_j) sides with the Fourier sign.
    kw = dict(n_freq=600)
    good = ride_response_naive(MODEL_1, V, CONICITY, delay_convention="fourier", **kw)
    printed = ride_response_naive(MODEL_1, V, CONICITY, delay_convention="as-printed", **kw)
    td = td_periodic.rms()
    assert _rel(td["C"], good.rms["C"]) < PERIODIC_RTOL
    assert _rel(td["C"], printed.rms["C"]) > 0.1


# --------------------------------------------------------------------------
# (b) batched == naive (thesis formulation)
# --------------------------------------------------------------------------
@pytest.mark.parametrize("preset, overrides", [("model-1-set-2", {"c_spsi": 1e6}), ("model-2-set-2", None),
                                               ("conventional", None)])
def test_naive_equals_batched(preset, overrides):
    model = build_vehicle(vehicle_parameters(preset, overrides))
    fast = ride_response(model, V, CONICITY)
    slow = ride_response_naive(model, V, CONICITY)
    assert fast.method == "batched" and slow.method == "naive"
    for p in POINTS:
        assert _rel(fast.weighted_rms[p], slow.weighted_rms[p]) < 1e-9
        assert _rel(fast.weighted_rms_continuous[p], slow.weighted_rms_continuous[p]) < 1e-9
        assert _rel(fast.rms[p], slow.rms[p]) < 1e-9
        np.testing.assert_allclose(fast.band_proportions[p], slow.band_proportions[p], rtol=1e-9)
    for k in STROKES:
        assert _rel(fast.stroke_rms[k], slow.stroke_rms[k]) < 1e-9
    np.testing.assert_allclose(fast.H_alignment, slow.H_alignment, rtol=1e-8, atol=1e-14)


# --------------------------------------------------------------------------
# (c) physics: analytic limits
# --------------------------------------------------------------------------
def test_quasi_static_limit_follows_track():
    # f -> 0: K q = B u with all wheelsets seeing the same input.  A rigid
    # lateral translation y solves it for alignment (E annihilates it, the
    # creep yaw moment 2 a0 f11 lambda/r0 (y - y_a) vanishes), so every body
    # follows the track with |H| -> 1 and no yaw or roll.  For cross-level the
    # yaw moment of Li, thesis, Eq. (2-12b) vanishes at y = r0 z_c / (2 a0):
    # the pure rolling line is shifted by r0/(2 a0) = 0.3125 per unit z_c.
    p = MODEL_1.params
    H_a, H_c = transfer_functions(MODEL_1, V, CONICITY, [1e-8])
    lat = [i for i, n in enumerate(DOF_NAMES) if n.startswith("y")]
    rot = [i for i, n in enumerate(DOF_NAMES) if not n.startswith("y")]
    np.testing.assert_allclose(H_a[0, lat], 1.0, atol=1e-6)
    np.testing.assert_allclose(H_a[0, rot], 0.0, atol=1e-6)
    np.testing.assert_allclose(H_c[0, lat], p.r0 / (2 * p.a0), atol=1e-6)
    np.testing.assert_allclose(H_c[0, rot], 0.0, atol=1e-6)


def test_low_frequency_psd_is_w4_times_track_psd():
    # Eq. (2-30): S_acc = w^4 S_disp; with the carbody following the track at
    # low frequency, S_acc(P) -> w^4 (S_a + (r0/2a0)^2 S_c) at every point, and
    # the strokes vanish relative to the track displacement.
    p = MODEL_1.params
    r = ride_response(MODEL_1, V, CONICITY, f_min=1e-4, f_max=1e-3, n_freq=20)
    S_a, S_c = ride.track_temporal_psd(r.f, V)
    ref = (2 * np.pi * r.f) ** 4 * (S_a + (p.r0 / (2 * p.a0)) ** 2 * S_c)
    for pt in POINTS:
        np.testing.assert_allclose(r.acceleration_psd[pt], ref, rtol=2e-4)
    for k in STROKES:
        assert np.all(r.stroke_psd[k] < 1e-6 * S_a)
    assert all(np.isnan(r.band_proportions[pt]).all() for pt in POINTS)  # band misses 0.1-10 Hz


def test_psd_units_and_indices_consistent(fd):
    # one-sided temporal PSD: S(f) = S_spatial(f/v)/v (Eq. 2-37)
    from track_fmu.irregularities import alignment_psd
    S_a, _ = ride.track_temporal_psd(fd.f, V)
    np.testing.assert_allclose(S_a, alignment_psd(fd.f / V, "thesis") / V)
    # Eq. (5-7) with Table 5.1 and the continuous W_d filter agree closely
    for p in POINTS:
        assert _rel(fd.weighted_rms[p], fd.weighted_rms_continuous[p]) < 0.02
        np.testing.assert_allclose(np.sum(fd.band_proportions[p] ** 2), 1.0, rtol=1e-9)  # Eq. (5-16b)
    # at h0 = 0 the middle point sees only y_b, and A/E differ by the yaw sign
    rows = ride.acceleration_rows(MODEL_1)
    assert rows[2, DOF_INDEX["y_b"]] == 1.0 and np.count_nonzero(rows[2]) == 1
    assert rows[0, DOF_INDEX["psi_b"]] == MODEL_1.params.l_end == -rows[4, DOF_INDEX["psi_b"]]


def test_to_dict_is_json(fd):
    d = json.loads(json.dumps(fd.to_dict()))
    for key in ("weighted_rms_mg", "weighted_rms_continuous_mg", "stroke_rms_mm", "band_proportions",
                "speed_kmh", "conicity", "track", "f_range_hz", "n_freq", "mean_band_ratios"):
        assert key in d
    assert set(d["weighted_rms_mg"]) == set(POINTS)
    assert set(d["stroke_rms_mm"]) == set(STROKES)
    assert d["f_range_hz"] == [0.1, 100.0] and d["n_freq"] == 2000 and d["track"] == "thesis"
    assert "spectra" in fd.to_dict(include_spectra=True)


# --------------------------------------------------------------------------
# (d) errors
# --------------------------------------------------------------------------
@pytest.mark.parametrize("speed", [0.0, -10.0, float("nan"), float("inf"), None, "fast"])
def test_bad_speed(speed):
    with pytest.raises(ParameterError, match="speed"):
        ride_response(MODEL_1, speed, CONICITY)
    with pytest.raises(ValueError, match="speed"):
        simulate_ride_time_domain(MODEL_1, speed, CONICITY, duration=10.0)


@pytest.mark.parametrize("conicity", [0.0, -0.1, float("nan")])
def test_bad_conicity(conicity):
    with pytest.raises(ParameterError, match="conicity"):
        ride_response(MODEL_1, V, conicity)
    with pytest.raises(ParameterError, match="conicity"):
        ride_response_naive(MODEL_1, V, conicity, n_freq=10)


def test_bad_track_and_band():
    with pytest.raises(ParameterError, match="nope"):
        ride_response(MODEL_1, V, CONICITY, track="nope")
    with pytest.raises(ParameterError):
        simulate_ride_time_domain(MODEL_1, V, CONICITY, track="fra9", duration=10.0)
    with pytest.raises(ParameterError, match="f_max"):
        ride_response(MODEL_1, V, CONICITY, f_min=10.0, f_max=1.0)
    with pytest.raises(ParameterError, match="n_freq"):
        ride_response(MODEL_1, V, CONICITY, n_freq=1)
    with pytest.raises(ParameterError, match="dt"):
        simulate_ride_time_domain(MODEL_1, V, CONICITY, duration=10.0, dt=0.01)  # f_max 100 Hz


def test_unstable_vehicle_has_no_ride_response():
    # Model I Set 2 without secondary yaw damping: critical speed ~316 km/h at lambda = 0.1
    model = build_vehicle(vehicle_parameters("model-1-set-2"))
    with pytest.raises(InstabilityError, match="unstable"):
        ride_response(model, 400.0 * KMH, CONICITY)
