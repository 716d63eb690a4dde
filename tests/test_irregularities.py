"""Physics tests of track_fmu.irregularities.

Each test compares with an analytic value or an independent quadrature and
states its tolerance and source.
"""

import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import integrate

from bogie_core.errors import ParameterError  # noqa: E402

try:
    import track_fmu  # noqa: F401
except ImportError:  # pytest run from outside the project root
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from track_fmu import (
    DEFAULT_BAND,
    FRA_OMEGA_C,
    IrregularityField,
    SpectralSeries,
    alignment_psd,
    crosslevel_psd,
    fra_alignment_psd,
    fra_crosslevel_psd,
    psd_variance,
    synthesise_irregularity,
    temporal_psd,
    thesis_alignment_psd,
    thesis_alignment_psd_si,
    thesis_crosslevel_psd,
    thesis_crosslevel_psd_si,
)

A, P1C, P2C, P1A, P2A = 0.3e-4, 7.1e-3, 4.0e-2, 10.0e-3, 5.6e-2  # Li, thesis, Table 2.3


# ---------------------------------------------------------------- PSD formulas
def test_thesis_psds_at_break_frequencies():
    # Li, thesis, Eq. (2-35) (with phi^2 + phi_2c^2) at phi = phi_2c:
    #   S_c = A / (2 (phi_2c^2 + phi_1c^2));
    # Eq. (2-36) at phi = phi_1a: S_a = 2 A phi_2a^2 / (phi_1a^2 (phi_1a^2 + phi_2a^2)).
    # Tolerance 1e-13 relative (pure arithmetic).
    assert thesis_crosslevel_psd(P2C) == pytest.approx(A / (2 * (P2C**2 + P1C**2)), rel=1e-13)
    assert thesis_alignment_psd(P1A) == pytest.approx(
        2 * A * P2A**2 / (P1A**2 * (P1A**2 + P2A**2)), rel=1e-13)
    # low-frequency plateau of the cross-level: A / phi_1c^2
    assert thesis_crosslevel_psd(1e-9) == pytest.approx(A / P1C**2, rel=1e-10)
    # the misprinted (phi + phi_2c^2) would give a different value at phi_2c
    wrong = A * P2C**2 / ((P2C**2 + P1C**2) * (P2C + P2C**2))
    assert abs(thesis_crosslevel_psd(P2C) / wrong - 1) > 0.5


def test_imperial_to_si_preserves_variance():
    # S_SI(n) = S(n/3.28084) 0.0254^2/3.28084 must give the same variance over the
    # same band: int S_SI dn [m^2] = 0.0254^2 int S dphi [in^2].  quad, 1e-8 rel.
    n1, n2 = 1 / 200, 1 / 2
    for si, imp in [(thesis_alignment_psd_si, thesis_alignment_psd),
                    (thesis_crosslevel_psd_si, thesis_crosslevel_psd)]:
        v_si = psd_variance(si, n1, n2)
        v_imp = integrate.quad(imp, n1 / 3.28084, n2 / 3.28084, epsrel=1e-12, limit=200)[0]
        assert v_si == pytest.approx(0.0254**2 * v_imp, rel=1e-8)


def test_fra_si_forms_analytic_points():
    # Garg & Dukkipati SI forms at Omega = Omega_c:
    #   S_a = k A_a / (2 Omega_c^2); class 6 A_a = 0.0339 cm^2 rad/m, k = 0.25.
    #   S_c = 4 k A_v / (2 (Omega_c^2 + Omega_s^2)); class 6 A_v = 0.0339, Omega_s = 0.438.
    # Converted cm^2 -> m^2.  Tolerance 1e-13 relative.
    wc = FRA_OMEGA_C
    assert fra_alignment_psd(wc, 6) == pytest.approx(1e-4 * 0.25 * 0.0339 / (2 * wc**2), rel=1e-13)
    assert fra_crosslevel_psd(wc, 6) == pytest.approx(
        1e-4 * 0.25 * 0.0339 * 4 / (2 * (wc**2 + 0.438**2)), rel=1e-13)
    # class 1 is rougher than class 6 at every frequency
    om = np.geomspace(0.01, 10, 20)
    assert np.all(fra_alignment_psd(om, 1) > fra_alignment_psd(om, 6))


def test_common_representation_conversion_preserves_variance():
    # S_n(n) = 2 pi S_Omega(2 pi n): variance over a band is unchanged
    # (dOmega = 2 pi dn).  quad, 1e-8 relative.
    n1, n2 = 1 / 300, 1 / 1.5
    v_n = psd_variance(lambda n: alignment_psd(n, "fra4"), n1, n2)
    v_om = integrate.quad(lambda w: fra_alignment_psd(w, 4), 2 * np.pi * n1, 2 * np.pi * n2,
                          epsrel=1e-12, limit=200)[0]
    assert v_n == pytest.approx(v_om, rel=1e-8)
    # cross-level: half_difference = difference / 4 (z_c = dz/2, Li Eq. 1-3)
    n = np.geomspace(1e-3, 1, 7)
    np.testing.assert_allclose(crosslevel_psd(n, "fra6"),
                               crosslevel_psd(n, "fra6", "difference") / 4, rtol=1e-15)
    np.testing.assert_allclose(crosslevel_psd(n, "thesis", "difference"),
                               thesis_crosslevel_psd_si(n), rtol=1e-15)


def test_thesis_alignment_close_to_fra_class_6_at_30_m():
    # Brief / Li, thesis, §5.1 ("class 6 of the American standard"): with our unit
    # reading of Table 2.3, Eq. (2-36) at wavelength 30 m is within 15 % of the FRA
    # class-6 SI alignment PSD (we find 4.5 %).
    n = 1 / 30.0
    ratio = alignment_psd(n, "thesis") / alignment_psd(n, "fra6")
    assert abs(ratio - 1) < 0.15
    # cross-level plateaus (long wavelength) agree within 10 % when both formulas
    # are read as the same quantity (module notes); we find 5.4 %.
    n = 1e-5
    ratio_c = crosslevel_psd(n, "thesis") / crosslevel_psd(n, "fra6")
    assert abs(ratio_c - 1) < 0.10


def test_temporal_psd_eq_2_37():
    # Li, thesis, Eq. (2-37): S(f) = S(f/v)/v; the variance over the mapped band
    # is unchanged.  quad, 1e-8 relative.
    v = 40.0
    psd = lambda n: alignment_psd(n, "fra6")
    f1, f2 = v / 300, v / 1.5
    vt = integrate.quad(lambda f: temporal_psd(psd, f, v), f1, f2, epsrel=1e-12, limit=400)[0]
    assert vt == pytest.approx(psd_variance(psd, f1 / v, f2 / v), rel=1e-8)


def test_bad_source_is_named():
    for bad in ["fra7", "FRA6", "", None, "class6"]:
        with pytest.raises(ParameterError, match=repr(bad).replace("(", r"\(")):
            alignment_psd(0.1, bad)
    with pytest.raises(ParameterError, match="'rail'"):
        crosslevel_psd(0.1, "fra6", quantity="rail")
    with pytest.raises(ValueError, match="fra0"):
        IrregularityField.from_source("fra0", 1)


# ---------------------------------------------------------------- synthesis
@pytest.mark.parametrize("source,channel", [("thesis", "alignment"), ("fra6", "crosslevel")])
def test_realisation_variance_equals_psd_integral(source, channel):
    # Sum of cosines with a_k = sqrt(2 S(n_k) dn_k): over a long record the sample
    # variance equals int_band S dn (Parseval).  Record 200 km at 0.5 m (50x the
    # longest wavelength, ~2x 1/dn_min); tolerance 5 % (brief).
    band = DEFAULT_BAND
    field = IrregularityField.from_source(source, seed=7, band=band)
    series = getattr(field, channel)
    psd = (lambda n: alignment_psd(n, source)) if channel == "alignment" else \
        (lambda n: crosslevel_psd(n, source))
    target = psd_variance(psd, *band)
    _, u = series.tabulate(0.0, 2e5, 0.5)
    assert np.var(u) == pytest.approx(target, rel=0.05)
    # the expected variance sum a_k^2/2 is a quadrature of the same integral: 1 %
    assert series.variance == pytest.approx(target, rel=0.01)


def test_determinism_and_seed_dependence():
    s = np.linspace(0.0, 500.0, 1001)
    psd = lambda n: alignment_psd(n, "fra6")
    u1 = synthesise_irregularity(psd, s, 3, 1 / 300, 1 / 1.5)
    u2 = synthesise_irregularity(psd, s, 3, 1 / 300, 1 / 1.5)
    u3 = synthesise_irregularity(psd, s, 4, 1 / 300, 1 / 1.5)
    np.testing.assert_array_equal(u1, u2)          # bit-identical
    assert np.max(np.abs(u1 - u3)) > 0.1 * np.std(u1)
    f1 = IrregularityField.from_source("thesis", 11)
    f2 = IrregularityField.from_source("thesis", 11)
    f3 = IrregularityField.from_source("thesis", 12)
    for a, b in zip(f1(s), f2(s)):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(f1.alignment(s), f3.alignment(s))
    # alignment and cross-level use independent streams: phases not shared
    assert not np.array_equal(f1.alignment.phases, f1.crosslevel.phases)
    # synthesise_irregularity equals the documented construction (jitter, then phases)
    rng = np.random.default_rng(3)
    jit = rng.random(2000)
    ph = rng.uniform(0, 2 * np.pi, 2000)
    ser = SpectralSeries.from_psd(psd, 3, 1 / 300, 1 / 1.5)
    np.testing.assert_array_equal(ser.phases, ph)
    edges = np.exp(np.log(1 / 300) + np.arange(2001) * np.log(200.0) / 2000)
    lo, hi = edges[:-1], edges[1:]
    np.testing.assert_allclose(ser.frequencies, lo + jit * (hi - lo), rtol=1e-12)
    np.testing.assert_allclose(ser.amplitudes, np.sqrt(2 * psd(ser.frequencies) * (hi - lo)),
                               rtol=1e-10)


def test_grid_interpolation_error_bound():
    # Linear interpolation error <= h^2/8 max|u''| <= h^2/8 sum a_k (2 pi n_k)^2
    # (standard interpolation bound); table values themselves exact to 1e-12 x sum|a|.
    field = IrregularityField.from_source("fra6", 5)
    h = 0.05
    g = field.with_grid(-20.0, 800.0, h)
    s = np.linspace(-20.0, 800.0, 2111) + 0.0123
    s = s[s <= 800.0]
    for exact, fast in [(field.alignment, g.alignment), (field.crosslevel, g.crosslevel)]:
        bound = h**2 / 8 * np.sum(exact.amplitudes * (2 * np.pi * exact.frequencies) ** 2)
        err = np.max(np.abs(fast(s) - exact.evaluate_direct(s)))
        assert err <= bound
        assert bound < 0.02 * np.sqrt(exact.variance)   # and the bound is small (< 2 % rms)
        sg, vals = exact.tabulate(-20.0, 800.0, h)
        idx = np.arange(0, sg.size, 97)
        np.testing.assert_allclose(vals[idx], exact.evaluate_direct(sg[idx]), rtol=0,
                                   atol=1e-12 * np.sum(exact.amplitudes))
    # outside the table the exact sum is used (bit-identical to direct)
    out = np.array([-100.0, 900.0])
    np.testing.assert_array_equal(g.alignment(out), field.alignment.evaluate_direct(out))
    # scalar in, scalar out
    assert np.ndim(g.alignment(10.0)) == 0 and np.ndim(field.crosslevel(10.0)) == 0
