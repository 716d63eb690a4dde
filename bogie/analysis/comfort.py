"""ISO 2631-1 frequency weighting W_d for lateral (horizontal) ride comfort.

Pure-physics helpers for the ride study of Li's thesis (Chapter 5):

* :data:`THIRD_OCTAVE_WEIGHTS` -- the one-third-octave weighting factors of
  Li, thesis, Table 5.1 (which quotes ISO/DIS 2631-1, ref. [106]), with the
  extraction garbling of the table corrected (see the comments there);
* :func:`wd_weighting` -- magnitude of the continuous W_d filter of
  ISO 2631-1:1997 Annex A;
* :func:`weighted_rms_third_octave` -- the band-wise weighted rms of
  Li, thesis, Eq. (5-7);
* :func:`weighted_rms_continuous` -- the same quantity with the continuous
  filter, ``sqrt(integral |W_d(f)|^2 S(f) df)``;
* :func:`band_proportions`, :func:`mean_band_ratios` -- the unweighted band
  proportions of Li, thesis, Eq. (5-16) and their means, Eq. (5-17);
* :func:`continuous_wd_filter_sos`, :func:`apply_wd` -- a digital
  (bilinear, prewarped) realisation of W_d for time-domain signals.

Conventions
-----------
Frequencies are in hertz [Hz]; angular frequencies in [rad/s] appear only
inside the filter formulas.  Acceleration spectra are one-sided power
spectral densities in [(m/s^2)^2/Hz], so that ``integral_0^inf S(f) df`` is the
mean square [(m/s^2)^2] (Li, thesis, Eq. (5-6)).  Spectra are sampled on a
strictly increasing grid and treated as the piecewise-linear interpolant of
the samples inside the grid and as zero outside it.

W_d (ISO 2631-1:1997, Annex A; Li, thesis, Table 5.1)
----------------------------------------------------
``W_d(s) = H_h(s) H_l(s) H_t(s)`` with ``s = j 2 pi f`` and

* band-limiting high-pass ``H_h = 1 / (1 + sqrt2 w1/s + (w1/s)^2)``,
  ``f1 = 0.4 Hz`` (2nd-order Butterworth, Q = 1/sqrt2);
* band-limiting low-pass ``H_l = 1 / (1 + sqrt2 s/w2 + (s/w2)^2)``,
  ``f2 = 100 Hz`` (2nd-order Butterworth, Q = 1/sqrt2);
* acceleration-velocity transition
  ``H_t = (1 + s/w3) / (1 + s/(Q4 w4) + (s/w4)^2)``, ``f3 = f4 = 2 Hz``,
  ``Q4 = 0.63``;
* no upward step (``H_s = 1``) for W_d.
"""

from __future__ import annotations

import numpy as np

from bogie_core.errors import ParameterError

__all__ = [
    "ParameterError",
    "ParameterError",
    "ParameterError",
    "ParameterError",
    "ParameterError",
    "WD_F1",
    "WD_F2",
    "WD_F3",
    "WD_F4",
    "WD_Q1",
    "WD_Q2",
    "WD_Q4",
    "THIRD_OCTAVE_WEIGHTS",
    "THIRD_OCTAVE_NOMINAL",
    "THIRD_OCTAVE_W",
    "THIRD_OCTAVE_CENTRES",
    "THIRD_OCTAVE_EDGES",
    "THESIS_RIDE_BANDS",
    "wd_weighting",
    "third_octave_band_rms",
    "weighted_rms_third_octave",
    "weighted_rms_continuous",
    "band_rms",
    "band_proportions",
    "mean_band_ratios",
    "continuous_wd_filter_sos",
    "apply_wd",
]


# --------------------------------------------------------------------------
# Errors
# --------------------------------------------------------------------------
# --------------------------------------------------------------------------
# W_d parameters, ISO 2631-1:1997 Annex A, Table A.1 (row W_d)
# --------------------------------------------------------------------------
#: Band-limiting high-pass corner [Hz] (ISO 2631-1:1997 Annex A).
WD_F1 = 0.4
#: Band-limiting low-pass corner [Hz] (ISO 2631-1:1997 Annex A).
WD_F2 = 100.0
#: Acceleration-velocity transition, numerator corner [Hz].
WD_F3 = 2.0
#: Acceleration-velocity transition, denominator corner [Hz].
WD_F4 = 2.0
#: Quality factor of the high-pass (2nd-order Butterworth) [-].
WD_Q1 = 1.0 / np.sqrt(2.0)
#: Quality factor of the low-pass (2nd-order Butterworth) [-].
WD_Q2 = 1.0 / np.sqrt(2.0)
#: Quality factor of the a-v transition [-].
WD_Q4 = 0.63


# --------------------------------------------------------------------------
# Table 5.1 (Li, thesis), one-third-octave weighting factors W_i
# --------------------------------------------------------------------------
# Columns: nominal band centre [Hz], weighting factor W_i [-].
#
# Notes on the text extraction of Table 5.1 (thesis line ~2734):
#  * The column is headed "W_i (dB)" but holds LINEAR factors (1.01 at 1 Hz,
#    0.202 at 10 Hz); no dB conversion is applied.
#  * CORRECTION 1: the third column prints "20.00 0.1270" as its first row.
#    The frequency must be 16.0 Hz (the column has to continue 12.5 Hz of the
#    second column, and W_d(15.85 Hz) = 0.1266 whereas W_d(20 Hz) = 0.100).
#    The factor 0.1270 is kept.
#  * CORRECTION 2: the second row of that column prints "25.00 0.1000", and
#    the third row "25.00 0.0796" as well: 25 Hz appears twice.  The second
#    row is 20.0 Hz (W_d(19.95 Hz) = 0.1004); the factor 0.1000 is kept, and
#    the third row 25.0 Hz 0.0796 is correct as printed.
#    So the true sequence is 12.5 0.160, 16.0 0.127, 20.0 0.100, 25.0 0.0796,
#    31.5 0.0630 ...
#  * The 12.5 Hz row prints "0.160" with one digit fewer than its neighbours;
#    it is kept as printed (W_d(12.59 Hz) = 0.1597, consistent).
#  * All 31 factors agree with the continuous W_d filter evaluated at the
#    exact band-centre frequencies 10**(x/10) Hz within 0.4 %
#    (see tests/test_comfort.py), which confirms the reading above.
_TABLE_5_1 = (
    (0.100, 0.0624),
    (0.125, 0.0987),
    (0.160, 0.1550),
    (0.200, 0.2420),
    (0.250, 0.3680),
    (0.315, 0.5330),
    (0.400, 0.7100),
    (0.500, 0.8540),
    (0.630, 0.9440),
    (0.800, 0.9910),
    (1.000, 1.0100),
    (1.250, 1.0100),
    (1.600, 0.9710),
    (2.000, 0.8910),
    (2.500, 0.7730),
    (3.150, 0.6400),
    (4.000, 0.5140),
    (5.000, 0.4080),
    (6.300, 0.3230),
    (8.000, 0.2550),
    (10.00, 0.2020),
    (12.50, 0.1600),
    (16.00, 0.1270),  # printed "20.00 0.1270" (correction 1)
    (20.00, 0.1000),  # printed "25.00 0.1000" (correction 2)
    (25.00, 0.0796),
    (31.50, 0.0630),
    (40.00, 0.0496),
    (50.00, 0.0387),
    (63.00, 0.0295),
    (80.00, 0.0213),
    (100.0, 0.0141),
)


def _readonly(a):
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


#: Table 5.1 of Li's thesis as a read-only (31, 2) array: column 0 the
#: nominal one-third-octave centre frequency [Hz] (0.1 ... 100 Hz), column 1
#: the linear W_d weighting factor W_i [-].  Source: Li, thesis, Table 5.1
#: (ISO/DIS 2631-1 [106]); extraction corrections documented in the source.
THIRD_OCTAVE_WEIGHTS = _readonly(_TABLE_5_1)

#: Nominal (preferred-number) band centres [Hz], shape (31,).
THIRD_OCTAVE_NOMINAL = _readonly(THIRD_OCTAVE_WEIGHTS[:, 0])

#: Weighting factors W_i [-] of Li, thesis, Table 5.1, shape (31,).
THIRD_OCTAVE_W = _readonly(THIRD_OCTAVE_WEIGHTS[:, 1])

# Band numbers x = -10 ... 20 of the base-ten one-third-octave series
# (ISO 2631-1:1997 Table 3 / IEC 61260): exact mid-band f_m = 10**(x/10) Hz.
_BAND_NUMBERS = np.arange(-10, 21)

#: Exact mid-band frequencies f_m = 10**(x/10) [Hz], x = -10 ... 20, shape
#: (31,).  The Table 5.1 factors are W_d evaluated at these frequencies (the
#: nominal labels 0.125, 0.16, 16, 80 Hz differ from them by 0.7 ... 1.6 %).
THIRD_OCTAVE_CENTRES = _readonly(10.0 ** (_BAND_NUMBERS / 10.0))

#: Band edges [Hz], shape (31, 2): lower, upper = f_m * 10**(-1/20),
#: f_m * 10**(+1/20).  Choice: base-ten exact edges, so that consecutive bands
#: share an edge exactly and every frequency is integrated exactly once (the
#: nominal centres times 2**(+-1/6) would leave gaps and overlaps, e.g.
#: 0.125*2**(1/6) = 0.1403 Hz < 0.16*2**(-1/6) = 0.1425 Hz).  10**(1/20) =
#: 1.12202 differs from 2**(1/6) = 1.12246 by 0.04 %.  The 31 bands span
#: 0.0891 ... 112.2 Hz.
THIRD_OCTAVE_EDGES = _readonly(
    np.column_stack(
        (
            THIRD_OCTAVE_CENTRES * 10.0 ** (-1.0 / 20.0),
            THIRD_OCTAVE_CENTRES * 10.0 ** (1.0 / 20.0),
        )
    )
)

#: The three bands of Li, thesis, Eq. (5-16) [Hz]: 0.1-0.315, 0.315-4.0,
#: 4.0-10.0 Hz (§5.3.1).
THESIS_RIDE_BANDS = ((0.1, 0.315), (0.315, 4.0), (4.0, 10.0))


# --------------------------------------------------------------------------
# Input checking
# --------------------------------------------------------------------------
def _check_grid(f, name="f"):
    """Return ``f`` as a float 1-D strictly increasing, non-negative array."""
    f = np.asarray(f, dtype=float)
    if f.ndim != 1:
        raise ParameterError(f"{name} must be 1-D, got shape {f.shape}")
    if f.size < 2:
        raise ParameterError(
            f"{name} must have at least 2 values, got {f.size}"
        )
    bad = ~np.isfinite(f)
    if bad.any():
        i = int(np.argmax(bad))
        raise ParameterError(f"{name} must be finite: {name}[{i}] = {f[i]}")
    if f[0] < 0.0:
        raise ParameterError(
            f"{name} must be non-negative [Hz]: {name}[0] = {f[0]}"
        )
    step = np.diff(f)
    if (step <= 0.0).any():
        i = int(np.argmax(step <= 0.0))
        raise ParameterError(
            f"{name} must be increasing: {name}[{i + 1}] = {f[i + 1]} <= "
            f"{name}[{i}] = {f[i]}"
        )
    return f


def _check_psd(f, psd, name="psd"):
    """Return ``(f, psd)`` checked: same length, finite, non-negative."""
    f = _check_grid(f)
    psd = np.asarray(psd, dtype=float)
    if psd.ndim != 1:
        raise ParameterError(f"{name} must be 1-D, got shape {psd.shape}")
    if psd.size != f.size:
        raise ParameterError(
            f"{name} has {psd.size} values but f has {f.size}"
        )
    bad = ~np.isfinite(psd)
    if bad.any():
        i = int(np.argmax(bad))
        raise ParameterError(f"{name} must be finite: {name}[{i}] = {psd[i]}")
    if (psd < 0.0).any():
        i = int(np.argmax(psd < 0.0))
        raise ParameterError(
            f"{name} must be non-negative [(m/s^2)^2/Hz]: {name}[{i}] = "
            f"{psd[i]}"
        )
    return f, psd


def _check_bands(bands):
    """Return ``bands`` as an (n, 2) array of contiguous increasing bands."""
    try:
        b = np.asarray(bands, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"bands must be a sequence of (low, high) pairs: {exc}")
    if b.ndim != 2 or b.shape[1] != 2 or b.shape[0] < 1:
        raise ParameterError(
            f"bands must be a sequence of (low, high) pairs [Hz], got shape "
            f"{b.shape}"
        )
    if not np.isfinite(b).all():
        raise ParameterError(f"bands must be finite, got {b.tolist()}")
    if (b[:, 0] < 0.0).any():
        i = int(np.argmax(b[:, 0] < 0.0))
        raise ParameterError(f"bands[{i}] = {tuple(b[i])} has a negative edge")
    if (b[:, 1] <= b[:, 0]).any():
        i = int(np.argmax(b[:, 1] <= b[:, 0]))
        raise ParameterError(
            f"bands[{i}] = {tuple(b[i])} must have low < high [Hz]"
        )
    for i in range(b.shape[0] - 1):
        if not np.isclose(b[i, 1], b[i + 1, 0], rtol=1e-12, atol=0.0):
            raise ParameterError(
                f"bands must be contiguous: bands[{i}] ends at {b[i, 1]} Hz "
                f"but bands[{i + 1}] starts at {b[i + 1, 0]} Hz"
            )
    return b


def _check_fs(fs):
    try:
        fs = float(fs)
    except (TypeError, ValueError):
        raise ParameterError(f"fs must be a number [Hz], got {fs!r}")
    if not np.isfinite(fs) or fs <= 0.0:
        raise ParameterError(f"fs must be positive and finite [Hz], got {fs}")
    return fs


# --------------------------------------------------------------------------
# Continuous W_d
# --------------------------------------------------------------------------
def _wd_complex(f):
    """Complex W_d(j 2 pi f) for a float array ``f`` [Hz] (no checks)."""
    s = 2j * np.pi * f
    w1, w2 = 2 * np.pi * WD_F1, 2 * np.pi * WD_F2
    w3, w4 = 2 * np.pi * WD_F3, 2 * np.pi * WD_F4
    hh = s**2 / (s**2 + w1 / WD_Q1 * s + w1**2)
    hl = w2**2 / (s**2 + w2 / WD_Q2 * s + w2**2)
    ht = (1.0 + s / w3) / (1.0 + s / (WD_Q4 * w4) + (s / w4) ** 2)
    return hh * hl * ht


def wd_weighting(f):
    """Magnitude of the continuous ISO 2631-1 W_d weighting.

    Parameters
    ----------
    f : float or array_like
        Frequency [Hz], non-negative, any shape.

    Returns
    -------
    float or numpy.ndarray
        ``|W_d(j 2 pi f)|`` [-], same shape as `f` (a float for scalar `f`).

    Raises
    ------
    ParameterError
        If `f` holds a negative or non-finite value.

    Notes
    -----
    ISO 2631-1:1997 Annex A: high-pass f1 = 0.4 Hz and low-pass f2 = 100 Hz
    (2nd-order Butterworth, Q = 1/sqrt2), a-v transition f3 = f4 = 2 Hz,
    Q4 = 0.63, no upward step.  It reproduces Li, thesis, Table 5.1 within
    0.4 % at the exact band centres 10**(x/10) Hz (10 Hz: 0.2017 vs 0.202).
    At the nominal labels the agreement is within 1 % except at 0.125, 0.16,
    16 and 80 Hz, where the label differs from the exact centre by 0.7-1.6 %.
    """
    fa = np.asarray(f, dtype=float)
    if not np.isfinite(fa).all():
        raise ParameterError(f"f must be finite, got {f!r}")
    if (fa < 0.0).any():
        raise ParameterError(
            f"f must be non-negative [Hz], got min(f) = {fa.min()}"
        )
    out = np.abs(_wd_complex(fa))
    if out.ndim == 0:
        return float(out)
    return out


# --------------------------------------------------------------------------
# Band integration
# --------------------------------------------------------------------------
def _cumulative_at(f, psd, x):
    """Integral of the piecewise-linear PSD from ``f[0]`` to ``x``.

    ``x`` is clipped to ``[f[0], f[-1]]`` (PSD = 0 outside the grid).  For
    ``x`` between grid points this equals the trapezoidal rule on the grid
    with the PSD linearly interpolated at ``x``, so ``F(b) - F(a)`` is the
    trapezoidal integral over the grid restricted to ``[a, b]`` with
    interpolated end values, and adjacent bands are integrated exactly once.
    """
    df = np.diff(f)
    cum = np.concatenate(([0.0], np.cumsum(0.5 * (psd[1:] + psd[:-1]) * df)))
    x = np.clip(np.asarray(x, dtype=float), f[0], f[-1])
    k = np.clip(np.searchsorted(f, x, side="right") - 1, 0, f.size - 2)
    t = x - f[k]
    px = psd[k] + (psd[k + 1] - psd[k]) * (t / df[k])
    return cum[k] + 0.5 * (psd[k] + px) * t


def _band_mean_squares(f, psd, lower, upper):
    """Mean squares [(m/s^2)^2] of the PSD over the bands [lower, upper]."""
    ms = _cumulative_at(f, psd, upper) - _cumulative_at(f, psd, lower)
    # round-off can leave -1e-30 for an empty band
    return np.maximum(ms, 0.0)


def band_rms(f, psd, bands):
    """Unweighted rms of a PSD in arbitrary frequency bands.

    Parameters
    ----------
    f : array_like, shape (n,)
        Frequency grid [Hz], strictly increasing, non-negative.
    psd : array_like, shape (n,)
        One-sided PSD [(m/s^2)^2/Hz] (or [unit^2/Hz] for any other quantity).
    bands : sequence of (low, high)
        Band limits [Hz]; need not be contiguous here.

    Returns
    -------
    numpy.ndarray, shape (len(bands),)
        ``sqrt(integral_low^high psd df)`` [m/s^2], trapezoidal rule on the
        grid restricted to each band, PSD interpolated linearly at the edges
        and taken as zero outside the grid (Li, thesis, Eq. (5-6)).
    """
    f, psd = _check_psd(f, psd)
    b = np.asarray(bands, dtype=float)
    if b.ndim != 2 or b.shape[1] != 2:
        raise ParameterError(
            f"bands must be a sequence of (low, high) pairs [Hz], got shape "
            f"{b.shape}"
        )
    if (b[:, 1] < b[:, 0]).any():
        i = int(np.argmax(b[:, 1] < b[:, 0]))
        raise ParameterError(f"bands[{i}] = {tuple(b[i])} must have low <= high")
    return np.sqrt(_band_mean_squares(f, psd, b[:, 0], b[:, 1]))


def third_octave_band_rms(f, psd):
    """Unweighted rms a_i in the 31 one-third-octave bands 0.1 ... 100 Hz.

    Parameters
    ----------
    f : array_like, shape (n,)
        Frequency grid [Hz], strictly increasing, non-negative.
    psd : array_like, shape (n,)
        One-sided acceleration PSD [(m/s^2)^2/Hz].

    Returns
    -------
    numpy.ndarray, shape (31,)
        a_i [m/s^2] over the bands :data:`THIRD_OCTAVE_EDGES`, aligned with
        :data:`THIRD_OCTAVE_WEIGHTS`.
    """
    f, psd = _check_psd(f, psd)
    ms = _band_mean_squares(
        f, psd, THIRD_OCTAVE_EDGES[:, 0], THIRD_OCTAVE_EDGES[:, 1]
    )
    return np.sqrt(ms)


def weighted_rms_third_octave(f, psd, return_bands=False, *, fmin=0.1,
                              fmax=100.0):
    """Weighted rms acceleration of Li, thesis, Eq. (5-7).

    ``a_w = sqrt(sum_i (W_i a_i)^2)`` with W_i from Table 5.1 and a_i the rms
    acceleration in one-third-octave band i.

    Parameters
    ----------
    f : array_like, shape (n,)
        Frequency grid [Hz], strictly increasing, non-negative.
    psd : array_like, shape (n,)
        One-sided acceleration PSD [(m/s^2)^2/Hz] sampled on `f`.
    return_bands : bool, optional
        If True also return the 31 band rms values a_i [m/s^2].
    fmin, fmax : float, optional
        Only bands whose nominal centre lies in ``[fmin, fmax]`` [Hz] enter
        the sum.  Default 0.1 ... 100 Hz, all 31 bands of Table 5.1 (the
        thesis figures quote "acceleration rms's on 0.1-100Hz").  The
        extraction prints the sum of Eq. (5-7) as "sum_23": the 23 bands
        0.5 ... 80 Hz of ISO 2631-1 for comfort, obtained with
        ``fmin=0.5, fmax=80``.

    Returns
    -------
    a_w : float
        Weighted rms acceleration [m/s^2].
    a_i : numpy.ndarray, shape (31,)
        Only if `return_bands`: the unweighted band rms [m/s^2] of all 31
        bands (aligned with :data:`THIRD_OCTAVE_WEIGHTS`, including those
        excluded from the sum by `fmin`/`fmax`).

    Notes
    -----
    Band i spans :data:`THIRD_OCTAVE_EDGES` [i] (base-ten exact edges
    ``10**((x -+ 1/2)/10)`` Hz, contiguous).  a_i^2 is the trapezoidal
    integral of the PSD over the grid restricted to the band, with the PSD
    interpolated linearly at the band edges, so that every part of the grid
    is integrated exactly once; the PSD is taken as zero outside the grid.
    """
    a_i = third_octave_band_rms(f, psd)
    fmin = float(fmin)
    fmax = float(fmax)
    if not fmin <= fmax:
        raise ParameterError(f"fmin = {fmin} Hz must not exceed fmax = {fmax} Hz")
    sel = (THIRD_OCTAVE_NOMINAL >= fmin * (1 - 1e-9)) & (
        THIRD_OCTAVE_NOMINAL <= fmax * (1 + 1e-9)
    )
    if not sel.any():
        raise ParameterError(
            f"no one-third-octave band has its nominal centre in "
            f"[{fmin}, {fmax}] Hz"
        )
    a_w = float(np.sqrt(np.sum((THIRD_OCTAVE_W[sel] * a_i[sel]) ** 2)))
    if return_bands:
        return a_w, a_i
    return a_w


def weighted_rms_continuous(f, psd):
    """Weighted rms acceleration with the continuous W_d filter.

    Parameters
    ----------
    f : array_like, shape (n,)
        Frequency grid [Hz], strictly increasing, non-negative.
    psd : array_like, shape (n,)
        One-sided acceleration PSD [(m/s^2)^2/Hz] sampled on `f`.

    Returns
    -------
    float
        ``sqrt(integral |W_d(f)|^2 psd(f) df)`` [m/s^2], trapezoidal rule on
        the grid (ISO 2631-1:1997 Annex A filter; cf. Li, thesis, Eq. (5-6)).
    """
    f, psd = _check_psd(f, psd)
    w2 = np.abs(_wd_complex(f)) ** 2
    return float(np.sqrt(max(np.trapezoid(w2 * psd, f), 0.0)))


# --------------------------------------------------------------------------
# Eq. (5-16), (5-17): band proportions
# --------------------------------------------------------------------------
def band_proportions(f, psd, bands=THESIS_RIDE_BANDS):
    """Unweighted rms proportions theta_i of Li, thesis, Eq. (5-16).

    Parameters
    ----------
    f : array_like, shape (n,)
        Frequency grid [Hz], strictly increasing, non-negative.
    psd : array_like, shape (n,)
        One-sided PSD [(m/s^2)^2/Hz] (any quantity: the ratio is unitless).
    bands : sequence of (low, high), optional
        Contiguous, increasing bands [Hz]; default the thesis bands
        0.1-0.315, 0.315-4.0, 4.0-10.0 Hz.

    Returns
    -------
    numpy.ndarray, shape (len(bands),)
        ``theta_i = rms_band_i / rms_total`` [-], with rms_total the rms over
        ``bands[0][0] ... bands[-1][1]`` (0.1-10 Hz by default).  Because the
        bands are contiguous, ``sum theta_i^2 = 1`` (Eq. (5-16b)).

    Raises
    ------
    ParameterError
        If the bands are not contiguous increasing (low, high) pairs.
    ParameterError
        If the PSD integrates to zero over the total range.
    """
    f, psd = _check_psd(f, psd)
    b = _check_bands(bands)
    ms = _band_mean_squares(f, psd, b[:, 0], b[:, 1])
    total = float(_band_mean_squares(f, psd, b[0, 0], b[-1, 1]))
    if total <= 0.0:
        raise ParameterError(
            f"psd integrates to zero over {b[0, 0]}-{b[-1, 1]} Hz: "
            f"proportions undefined"
        )
    return np.sqrt(ms / total)


def mean_band_ratios(f, psds, bands=THESIS_RIDE_BANDS):
    """Mean band ratios phi_k of Li, thesis, Eq. (5-17).

    ``phi_k = (theta_kA + theta_kB + theta_kC) / 3`` for points A, B, C,
    generalised to any number of points: the mean over points of the
    Eq. (5-16) proportions.

    Parameters
    ----------
    f : array_like, shape (n,)
        Frequency grid [Hz], strictly increasing, non-negative.
    psds : array_like, shape (n_points, n)
        One PSD [(m/s^2)^2/Hz] per point (e.g. carbody points A, C, E).
    bands : sequence of (low, high), optional
        As in :func:`band_proportions`.

    Returns
    -------
    numpy.ndarray, shape (len(bands),)
        phi_k [-].

    Notes
    -----
    The extraction prints ``phi_3 = (theta_2A + theta_2B + theta_2C)/3``, a
    misprint: phi_3 must average the band-3 (4.0-10.0 Hz) proportions
    theta_3A, theta_3B, theta_3C, otherwise phi_3 would equal phi_2.  The
    text of §5.3.1 names the points A, C and E where Eq. (5-17) writes A, B,
    C; the points are simply the rows of `psds`.
    """
    p = np.asarray(psds, dtype=float)
    if p.ndim != 2:
        raise ParameterError(
            f"psds must be 2-D (n_points, n_frequencies), got shape {p.shape}"
        )
    if p.shape[0] < 1:
        raise ParameterError("psds must hold at least one point")
    thetas = np.array(
        [band_proportions(f, row, bands) for row in p]
    )
    return thetas.mean(axis=0)


# --------------------------------------------------------------------------
# Digital realisation
# --------------------------------------------------------------------------
def _prewarp(f0, fs):
    """Prewarped analogue angular frequency [rad/s] for corner f0 [Hz]."""
    return 2.0 * fs * np.tan(np.pi * f0 / fs)


def continuous_wd_filter_sos(fs, *, include_lowpass=True):
    """Digital second-order-sections realisation of W_d.

    Each analogue section of ISO 2631-1:1997 Annex A (high-pass, low-pass,
    a-v transition) is mapped by the bilinear transform with its corner
    frequencies prewarped, so that the digital corners coincide with the
    analogue ones.

    Parameters
    ----------
    fs : float
        Sample rate [Hz].  With the low-pass it must exceed 2 f2 = 200 Hz.
    include_lowpass : bool, optional
        Include the 100 Hz band-limiting low-pass (default True).  Set False
        for sample rates <= 200 Hz: the low-pass alters |W_d| by less than
        0.1 % below 10 Hz and by 3 % at 50 Hz.

    Returns
    -------
    numpy.ndarray, shape (3, 6) or (2, 6)
        Second-order sections ``[b0, b1, b2, 1, a1, a2]`` for
        :func:`scipy.signal.sosfilt`.

    Notes
    -----
    The bilinear transform compresses the frequency axis towards fs/2, so
    the digital magnitude departs from |W_d| near Nyquist.  Checked against
    :func:`wd_weighting` (tests/test_comfort.py): the error is below 1 % for
    ``f <= min(fs/20, 100 Hz)`` (0.13 % below 10 Hz at fs = 500 Hz).  Use
    ``fs >= 20 x`` the highest frequency of interest.

    Raises
    ------
    ParameterError
        If `fs` is not positive, or a corner frequency is not below fs/2.
    """
    fs = _check_fs(fs)
    corners = [("f1", WD_F1), ("f3", WD_F3), ("f4", WD_F4)]
    if include_lowpass:
        corners.append(("f2", WD_F2))
    for name, fc in corners:
        if not fc < 0.5 * fs:
            hint = (
                " (pass include_lowpass=False to omit the 100 Hz low-pass)"
                if name == "f2"
                else ""
            )
            raise ParameterError(
                f"fs = {fs} Hz is too low: W_d corner {name} = {fc} Hz must be "
                f"below fs/2 = {0.5 * fs} Hz{hint}"
            )

    sections = []
    w1 = _prewarp(WD_F1, fs)
    sections.append(([1.0, 0.0, 0.0], [1.0, w1 / WD_Q1, w1**2]))
    w3 = _prewarp(WD_F3, fs)
    w4 = _prewarp(WD_F4, fs)
    sections.append(([0.0, w4**2 / w3, w4**2], [1.0, w4 / WD_Q4, w4**2]))
    if include_lowpass:
        w2 = _prewarp(WD_F2, fs)
        sections.append(([0.0, 0.0, w2**2], [1.0, w2 / WD_Q2, w2**2]))

    sos = np.zeros((len(sections), 6))
    for i, (b, a) in enumerate(sections):
        bz, az = _scipy_signal().bilinear(b, a, fs=fs)
        bz = np.concatenate((np.zeros(3 - bz.size), bz))
        az = np.concatenate((np.zeros(3 - az.size), az))
        sos[i, :3] = bz / az[0]
        sos[i, 3:] = az / az[0]
    return sos


def apply_wd(signal, fs, *, axis=-1, include_lowpass=True):
    """Filter an acceleration time history with the W_d weighting.

    Parameters
    ----------
    signal : array_like
        Acceleration samples [m/s^2] at uniform spacing 1/fs [s].
    fs : float
        Sample rate [Hz].
    axis : int, optional
        Time axis of `signal` (default last).
    include_lowpass : bool, optional
        See :func:`continuous_wd_filter_sos`.

    Returns
    -------
    numpy.ndarray
        W_d-weighted acceleration [m/s^2], same shape as `signal`.

    Notes
    -----
    Causal filtering (:func:`scipy.signal.sosfilt`) from rest: discard the
    start-up transient, a few seconds (the 0.4 Hz high-pass decays with time
    constant sqrt2/(2 pi 0.4 Hz) = 0.56 s), before computing the rms.  Do not
    use forward-backward filtering, which would apply |W_d|^2.
    """
    x = np.asarray(signal, dtype=float)
    if x.ndim == 0 or x.size == 0:
        raise ParameterError(f"signal must be a non-empty array, got shape {x.shape}")
    if not np.isfinite(x).all():
        raise ParameterError("signal must be finite (contains NaN or inf)")
    sos = continuous_wd_filter_sos(fs, include_lowpass=include_lowpass)
    return _scipy_signal().sosfilt(sos, x, axis=axis)


def _scipy_signal():
    # scipy.signal takes about a second to import and only the time-domain W_d filter needs it: the
    # frequency-domain analyses (and every sweep worker process) start without it
    from scipy import signal

    return signal
