"""Tests of bogie.analysis.comfort: ISO 2631-1 W_d weighting and the ride indices of
Li, thesis, Eq. (5-7), (5-16), (5-17) and Table 5.1."""

import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import signal

from bogie_core.errors import ParameterError  # noqa: E402

try:
    from bogie.analysis import comfort
except ImportError:  # pytest run from outside the project root
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from bogie.analysis import comfort

from bogie.analysis.comfort import (
    THIRD_OCTAVE_CENTRES,
    THIRD_OCTAVE_EDGES,
    THIRD_OCTAVE_NOMINAL,
    THIRD_OCTAVE_W,
    THIRD_OCTAVE_WEIGHTS,
    apply_wd,
    band_proportions,
    band_rms,
    continuous_wd_filter_sos,
    mean_band_ratios,
    third_octave_band_rms,
    wd_weighting,
    weighted_rms_continuous,
    weighted_rms_third_octave,
)

# Nominal labels at which |W_d(nominal)| misses Table 5.1 by more than 1 %:
# the table is computed at the exact centres 10**(x/10) Hz and these labels
# differ from them by 0.7 ... 1.6 % (0.125 vs 0.1259, 0.16 vs 0.1585,
# 16 vs 15.85, 80 vs 79.43 Hz) on a steep part of the weighting.
NOMINAL_LABEL_OUTLIERS = (0.125, 0.16, 16.0, 80.0)


# --------------------------------------------------------------------------
# Table 5.1
# --------------------------------------------------------------------------
def test_table_layout_and_corrected_rows():
    # Li, thesis, Table 5.1: 31 one-third-octave bands 0.1 ... 100 Hz.
    assert THIRD_OCTAVE_WEIGHTS.shape == (31, 2)
    assert THIRD_OCTAVE_NOMINAL[0] == 0.1 and THIRD_OCTAVE_NOMINAL[-1] == 100.0
    # Nominal labels round the base-ten series 10**(x/10) (ISO 2631-1 Table 3),
    # within 2 %; this fails if a garbled label (e.g. the doubled 25 Hz) is kept.
    np.testing.assert_allclose(THIRD_OCTAVE_NOMINAL, THIRD_OCTAVE_CENTRES, rtol=0.02)
    assert np.all(np.diff(THIRD_OCTAVE_NOMINAL) > 0)
    # Extraction corrections (Table 5.1 third column): printed "20.00 0.1270",
    # "25.00 0.1000", "25.00 0.0796" -> 16 Hz 0.127, 20 Hz 0.100, 25 Hz 0.0796.
    table = dict(zip(THIRD_OCTAVE_NOMINAL.tolist(), THIRD_OCTAVE_W.tolist()))
    assert table[12.5] == 0.160
    assert table[16.0] == 0.127
    assert table[20.0] == 0.100
    assert table[25.0] == 0.0796
    assert table[31.5] == 0.0630
    # Read-only constants.
    with pytest.raises(ValueError):
        THIRD_OCTAVE_WEIGHTS[0, 1] = 1.0


def test_band_edges_contiguous_one_third_octave():
    # Choice documented in comfort.py: base-ten edges f_m*10**(+-1/20);
    # consecutive bands share an edge exactly (tolerance: float round-off).
    lo, hi = THIRD_OCTAVE_EDGES[:, 0], THIRD_OCTAVE_EDGES[:, 1]
    np.testing.assert_allclose(hi[:-1], lo[1:], rtol=1e-12)
    np.testing.assert_allclose(np.sqrt(lo * hi), THIRD_OCTAVE_CENTRES, rtol=1e-12)
    # 10**(1/20) vs 2**(1/6): 0.04 % apart (IEC 61260 base-10 vs base-2).
    np.testing.assert_allclose(hi / THIRD_OCTAVE_CENTRES, 2 ** (1 / 6), rtol=5e-4)


def test_wd_reproduces_table_5_1_at_nominal_frequencies():
    # README / ISO 2631-1:1997 Annex A: the continuous W_d reproduces Li,
    # thesis, Table 5.1 within 1 % at the nominal frequencies (10 Hz: 0.202).
    assert wd_weighting(10.0) == pytest.approx(0.202, rel=0.01)
    ok = ~np.isin(THIRD_OCTAVE_NOMINAL, NOMINAL_LABEL_OUTLIERS)
    assert ok.sum() == 27
    np.testing.assert_allclose(
        wd_weighting(THIRD_OCTAVE_NOMINAL[ok]), THIRD_OCTAVE_W[ok], rtol=0.01
    )


def test_wd_bands_where_nominal_label_misses_table():
    # Bands 0.125, 0.16, 16, 80 Hz: |W_d(nominal)| is 1.1-2.1 % off Table 5.1
    # because the table (ISO 2631-1 Table 3) is evaluated at the exact centre
    # 10**(x/10) Hz, not at the rounded label.  At the exact centres all 31
    # factors agree within 0.5 % (max found 0.39 % at 20 Hz, table rounding).
    out = np.isin(THIRD_OCTAVE_NOMINAL, NOMINAL_LABEL_OUTLIERS)
    err_nominal = wd_weighting(THIRD_OCTAVE_NOMINAL) / THIRD_OCTAVE_W - 1
    assert np.all(np.abs(err_nominal[out]) > 0.01)
    assert np.all(np.abs(err_nominal[~out]) <= 0.01)
    err_exact = wd_weighting(THIRD_OCTAVE_CENTRES) / THIRD_OCTAVE_W - 1
    assert np.max(np.abs(err_exact)) < 0.005
    label_offset = THIRD_OCTAVE_NOMINAL[out] / THIRD_OCTAVE_CENTRES[out] - 1
    assert np.all(np.abs(label_offset) > 0.006)


def test_wd_weighting_shape_and_limits():
    # ISO 2631-1 Annex A: W_d(0) = 0 exactly (high-pass); peak 1.011 at 1 Hz
    # (Table 5.1 prints 1.010), tolerance 0.001; vectorised over any shape.
    assert wd_weighting(0.0) == 0.0
    assert isinstance(wd_weighting(1.0), float)
    f = np.array([[0.5, 1.0], [2.0, 4.0]])
    assert wd_weighting(f).shape == (2, 2)
    assert wd_weighting(1.0) == pytest.approx(1.011, abs=0.001)
    with pytest.raises(ParameterError, match="non-negative"):
        wd_weighting(-1.0)
    with pytest.raises(ParameterError, match="finite"):
        wd_weighting([1.0, np.nan])


# --------------------------------------------------------------------------
# Eq. (5-7) band integration
# --------------------------------------------------------------------------
def _grid_with_edges(n=4000):
    f = np.union1d(np.geomspace(0.05, 150.0, n), THIRD_OCTAVE_EDGES.ravel())
    return f


def test_flat_psd_band_rms_exact():
    # Trapezoidal rule is exact for a constant PSD: a_i^2 = S0 (hi - lo),
    # Li, thesis, Eq. (5-6); tolerance round-off 1e-12.
    s0 = 0.01  # (m/s^2)^2/Hz
    f = np.geomspace(0.05, 150.0, 97)  # edges NOT on the grid: interpolated
    psd = np.full_like(f, s0)
    a_w, a_i = weighted_rms_third_octave(f, psd, return_bands=True)
    width = THIRD_OCTAVE_EDGES[:, 1] - THIRD_OCTAVE_EDGES[:, 0]
    np.testing.assert_allclose(a_i, np.sqrt(s0 * width), rtol=1e-12)
    expected = np.sqrt(np.sum(THIRD_OCTAVE_W**2 * s0 * width))
    assert a_w == pytest.approx(expected, rel=1e-12)


def test_linear_psd_edges_interpolated_exactly():
    # PSD = c f is piecewise linear, so the trapezoid with linearly
    # interpolated band edges is exact: a_i^2 = c (hi^2 - lo^2)/2 (1e-12).
    c = 2e-3
    f = np.linspace(0.0, 200.0, 37)  # coarse: several bands inside one cell
    a_i = third_octave_band_rms(f, c * f)
    lo, hi = THIRD_OCTAVE_EDGES.T
    np.testing.assert_allclose(a_i, np.sqrt(c * (hi**2 - lo**2) / 2), rtol=1e-12)


def test_bands_partition_the_integral():
    # Each part of the grid is integrated exactly once: sum a_i^2 equals the
    # trapezoid over the first..last band edge (grid containing the edges,
    # sliced independently); random PSD, tolerance 1e-12.
    rng = np.random.default_rng(5)
    f = _grid_with_edges(3000)
    psd = rng.uniform(0.0, 1.0, f.size)
    a_i = third_octave_band_rms(f, psd)
    for i, (lo, hi) in enumerate(THIRD_OCTAVE_EDGES):
        m = (f >= lo * (1 - 1e-13)) & (f <= hi * (1 + 1e-13))
        assert a_i[i] ** 2 == pytest.approx(np.trapezoid(psd[m], f[m]), rel=1e-12)
    m = (f >= THIRD_OCTAVE_EDGES[0, 0] * (1 - 1e-13)) & (
        f <= THIRD_OCTAVE_EDGES[-1, 1] * (1 + 1e-13)
    )
    assert np.sum(a_i**2) == pytest.approx(np.trapezoid(psd[m], f[m]), rel=1e-12)


def test_narrowband_gives_table_factor():
    # Li, thesis, Eq. (5-7): energy in one band only -> a_w = W_i a_i.
    # The continuous filter then gives |W_d(f_m)| a_i, equal to W_i within the
    # Table-5.1 agreement at the exact centre (0.5 %).
    f = np.linspace(9.5, 10.5, 2001)  # inside the 10 Hz band (8.91-11.22 Hz)
    psd = np.exp(-0.5 * ((f - 10.0) / 0.05) ** 2)
    a_w, a_i = weighted_rms_third_octave(f, psd, return_bands=True)
    i10 = int(np.flatnonzero(THIRD_OCTAVE_NOMINAL == 10.0)[0])
    assert np.count_nonzero(a_i) == 1 and a_i[i10] > 0
    assert a_w == pytest.approx(0.202 * a_i[i10], rel=1e-12)
    assert weighted_rms_continuous(f, psd) == pytest.approx(a_w, rel=0.005)


def test_third_octave_vs_continuous_broadband():
    # Band-wise (Eq. 5-7) and continuous (ISO 2631-1 Annex A) weighting agree
    # for broadband spectra to within 1 % (W_d varies little inside a band;
    # found 0.1 % white, 0.04 % for 1/f^2).
    f = np.geomspace(0.05, 150.0, 20001)
    for psd in (np.ones_like(f), 1.0 / f**2):
        a3 = weighted_rms_third_octave(f, psd)
        ac = weighted_rms_continuous(f, psd)
        assert a3 == pytest.approx(ac, rel=0.01)


def test_band_selection_23_iso_comfort_bands():
    # Eq. (5-7) prints "sum_23": the 23 ISO 2631-1 comfort bands 0.5-80 Hz.
    f = np.geomspace(0.05, 150.0, 2001)
    psd = np.ones_like(f)
    a_w, a_i = weighted_rms_third_octave(f, psd, return_bands=True, fmin=0.5, fmax=80)
    sel = (THIRD_OCTAVE_NOMINAL >= 0.5) & (THIRD_OCTAVE_NOMINAL <= 80)
    assert sel.sum() == 23
    assert a_w == pytest.approx(np.sqrt(np.sum((THIRD_OCTAVE_W[sel] * a_i[sel]) ** 2)), rel=1e-12)
    assert a_w < weighted_rms_third_octave(f, psd)
    with pytest.raises(ParameterError, match="fmin"):
        weighted_rms_third_octave(f, psd, fmin=10, fmax=1)


def test_psd_outside_grid_is_zero():
    # Documented convention: PSD = 0 outside [f[0], f[-1]] (exact).
    f = np.array([1.0, 2.0])
    a_i = third_octave_band_rms(f, np.array([1.0, 1.0]))
    assert np.isclose(np.sum(a_i**2), 1.0, rtol=1e-12)
    assert a_i[0] == 0.0 and a_i[-1] == 0.0


# --------------------------------------------------------------------------
# Eq. (5-16), (5-17)
# --------------------------------------------------------------------------
def test_band_proportions_sum_of_squares_is_one():
    # Li, thesis, Eq. (5-16b): theta_1^2 + theta_2^2 + theta_3^2 = 1 (1e-12).
    rng = np.random.default_rng(1)
    f = np.sort(rng.uniform(0.0, 20.0, 500))
    psd = rng.uniform(0.0, 1.0, f.size) / (1 + f**2)
    theta = band_proportions(f, psd)
    assert theta.shape == (3,)
    assert np.sum(theta**2) == pytest.approx(1.0, abs=1e-12)
    # theta_i are the band rms over the 0.1-10 Hz rms (exact by construction).
    rms = band_rms(f, psd, [(0.1, 0.315), (0.315, 4.0), (4.0, 10.0), (0.1, 10.0)])
    np.testing.assert_allclose(theta, rms[:3] / rms[3], rtol=1e-12)


def test_band_proportions_single_band():
    # Energy only inside 0.315-4 Hz -> theta = (0, 1, 0), Eq. (5-16) (1e-12).
    f = np.linspace(0.0, 20.0, 2001)
    psd = np.where((f > 1.0) & (f < 2.0), 1.0, 0.0)
    np.testing.assert_allclose(band_proportions(f, psd), [0.0, 1.0, 0.0], atol=1e-12)
    with pytest.raises(ParameterError, match="zero"):
        band_proportions(f, np.where(f > 15, 1.0, 0.0))
    with pytest.raises(ParameterError, match="contiguous"):
        band_proportions(f, psd, bands=((0.1, 0.3), (0.315, 4.0)))
    with pytest.raises(ParameterError, match="low < high"):
        band_proportions(f, psd, bands=((0.3, 0.1),))


def test_mean_band_ratios_phi3_is_band3():
    # Li, thesis, Eq. (5-17), with the misprint phi_3 = mean(theta_2*)
    # corrected to mean(theta_3*): phi_k = mean over points of theta_k (1e-12).
    f = np.linspace(0.0, 20.0, 4001)
    point_a = np.where((f > 0.15) & (f < 0.25), 1.0, 0.0)  # band 1 only
    point_c = np.where((f > 1.0) & (f < 2.0), 1.0, 0.0)  # band 2 only
    point_e = np.where((f > 5.0) & (f < 8.0), 1.0, 0.0)  # band 3 only
    phi = mean_band_ratios(f, [point_a, point_c, point_e])
    np.testing.assert_allclose(phi, [1 / 3, 1 / 3, 1 / 3], atol=1e-12)
    phi = mean_band_ratios(f, [point_e, point_e, point_c])
    np.testing.assert_allclose(phi, [0.0, 1 / 3, 2 / 3], atol=1e-12)
    rng = np.random.default_rng(3)
    psds = rng.uniform(0, 1, (3, f.size))
    thetas = np.array([band_proportions(f, p) for p in psds])
    np.testing.assert_allclose(mean_band_ratios(f, psds), thetas.mean(axis=0), rtol=1e-12)
    with pytest.raises(ParameterError, match="2-D"):
        mean_band_ratios(f, psds[0])


# --------------------------------------------------------------------------
# Digital filter
# --------------------------------------------------------------------------
@pytest.mark.parametrize("freq", [1.0, 2.0, 5.0])
def test_apply_wd_sine_attenuation(freq):
    # A unit sine at 1, 2, 5 Hz comes out with amplitude |W_d(f)|
    # (ISO 2631-1 Annex A) within 2 % after the start-up transient (10 s,
    # ~18 time constants of the 0.4 Hz high-pass).
    fs = 500.0
    t = np.arange(0.0, 20.0, 1.0 / fs)
    y = apply_wd(np.sin(2 * np.pi * freq * t), fs)
    m = t >= 10.0
    basis = np.column_stack((np.sin(2 * np.pi * freq * t[m]), np.cos(2 * np.pi * freq * t[m])))
    coef, *_ = np.linalg.lstsq(basis, y[m], rcond=None)
    assert np.hypot(*coef) == pytest.approx(wd_weighting(freq), rel=0.02)


def test_sos_response_matches_continuous():
    # Bilinear + prewarping: digital |H| within 1 % of |W_d| for
    # f <= min(fs/20, 100 Hz) (documented accuracy), corners exact.
    for fs in (250.0, 500.0, 2000.0):
        sos = continuous_wd_filter_sos(fs)
        assert sos.shape == (3, 6)
        ff = np.geomspace(0.05, min(fs / 20, 100.0), 300)
        _, h = signal.sosfreqz(sos, worN=ff, fs=fs)
        np.testing.assert_allclose(np.abs(h), wd_weighting(ff), rtol=0.01)
    sos = continuous_wd_filter_sos(100.0, include_lowpass=False)
    assert sos.shape == (2, 6)
    ff = np.geomspace(0.05, 5.0, 200)
    _, h = signal.sosfreqz(sos, worN=ff, fs=100.0)
    np.testing.assert_allclose(np.abs(h), wd_weighting(ff), rtol=0.01)


def test_apply_wd_axis_and_errors():
    fs = 400.0
    x = np.random.default_rng(0).normal(size=(2, 800))
    y = apply_wd(x, fs)
    assert y.shape == x.shape
    np.testing.assert_allclose(apply_wd(x.T, fs, axis=0), y.T, rtol=1e-12, atol=1e-15)
    with pytest.raises(ParameterError, match="include_lowpass"):
        continuous_wd_filter_sos(150.0)
    with pytest.raises(ParameterError, match="positive"):
        continuous_wd_filter_sos(-1.0)
    with pytest.raises(ParameterError, match="finite"):
        apply_wd([0.0, np.nan], fs)


# --------------------------------------------------------------------------
# Input errors
# --------------------------------------------------------------------------
def test_input_errors_name_the_culprit():
    f = np.array([0.1, 1.0, 2.0, 3.0])
    with pytest.raises(ParameterError, match="psd has 3 values but f has 4"):
        weighted_rms_third_octave(f, [1.0, 1.0, 1.0])
    with pytest.raises(ParameterError, match="f must be increasing"):
        weighted_rms_continuous([0.1, 2.0, 1.0, 3.0], [1.0] * 4)
    with pytest.raises(ParameterError, match="non-negative"):
        band_proportions([-1.0, 1.0, 2.0, 3.0], [1.0] * 4)
    with pytest.raises(ParameterError, match=r"psd\[2\]"):
        third_octave_band_rms(f, [1.0, 1.0, -1.0, 1.0])
    with pytest.raises(ParameterError, match="1-D"):
        weighted_rms_third_octave(np.ones((2, 2)), np.ones((2, 2)))
    # All are ValueError subclasses.
    assert issubclass(ParameterError, ValueError)  # the one input-error class of bogie_core.errors
