"""Random track irregularities: alignment y_a and cross-level z_c.

Definitions (Li, thesis, Eq. (1-3)):

* alignment ``y_a = (y_rR + y_rL) / 2`` [m], lateral position of the track
  centre line, + = towards +y (left);
* cross-level ``z_c = (z_rR - z_rL) / 2`` [m], *half* the height difference
  of the rails.  The cross-level angle is ``z_c / a0`` (a0 = half gauge).

Common representation
---------------------
Every PSD handed out by :func:`alignment_psd` and :func:`crosslevel_psd` is a
**one-sided** spatial PSD ``S(n)`` in m^2/(cycles/m) versus spatial frequency
``n`` [cycles/m] (wavelength 1/n), with ``variance = int_0^inf S(n) dn``.
Conversions used:

* imperial: ``S_SI(n) = S(n / 3.28084 cycles/ft) * 0.0254^2 / 3.28084``
  (in^2 -> m^2, and d(phi) = dn / 3.28084);
* angular: ``S_n(n) = 2 pi S_Omega(2 pi n)`` (d(Omega) = 2 pi dn);
* temporal at speed v: ``S_f(f) = S_n(f / v) / v`` (Li, thesis, Eq. (2-37),
  (2-38)), see :func:`temporal_psd`.

Cross-level reading (uncertain, stated honestly)
------------------------------------------------
Both cross-level formulas used here (Li, thesis, Eq. (2-35) with Table 2.3,
and the FRA SI form below) are read as the PSD of the FRA cross-level, i.e.
the rail *height difference* ``dz = z_rR - z_rL``: the American standards
define cross-level that way, and the long-wavelength plateaus of the two
formulas then agree to 5 % (thesis ``A_c/phi_1c^2`` = 1.170e-4, FRA class 6
``2 pi 4 k A_v / Omega_s^2`` = 1.110e-4 m^2/(cycles/m)), which supports reading
them as the same quantity.  The thesis's z_c is half of dz, so by default
(``quantity="half_difference"``) the returned PSD is ``S_dz / 4``.  The
thesis itself never states a factor, so it may have fed Eq. (2-35) to z_c
directly; ``quantity="difference"`` returns ``S_dz``, which is what that
reading would use *as z_c* (2x the rms).

Synthesis band
--------------
:data:`DEFAULT_BAND` is wavelength 1.5 m to 300 m (n = 1/300 to 1/1.5
cycles/m), the range usually quoted for the FRA spectra (roughly 5 ft to
1000 ft); callers should state the band they use.  The red spectra make the
rms depend strongly on the long-wavelength limit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional, Tuple

import numpy as np

from bogie_core.errors import ParameterError

__all__ = [
    "ParameterError",
    "FT_PER_M",
    "M_PER_IN",
    "DEFAULT_BAND",
    "THESIS_TABLE_2_3",
    "FRA_K",
    "FRA_OMEGA_C",
    "FRA_A_ALIGNMENT",
    "FRA_A_VERTICAL",
    "FRA_OMEGA_S",
    "thesis_alignment_psd",
    "thesis_crosslevel_psd",
    "thesis_alignment_psd_si",
    "thesis_crosslevel_psd_si",
    "fra_alignment_psd",
    "fra_crosslevel_psd",
    "alignment_psd",
    "crosslevel_psd",
    "temporal_psd",
    "psd_variance",
    "synthesise_irregularity",
    "SpectralSeries",
    "IrregularityField",
    "SOURCES",
]


#: feet per metre [ft/m]; 1 cycle/ft = 3.28084 cycles/m.
FT_PER_M = 3.28084
#: metres per inch [m/in].
M_PER_IN = 0.0254

#: Default synthesis band (n_min, n_max) [cycles/m]: wavelengths 300 m .. 1.5 m.
DEFAULT_BAND = (1.0 / 300.0, 1.0 / 1.5)

#: Li, thesis, Table 2.3 (American track standard).  Our reading of the
#: ambiguous units: phi in cycles/ft, A in in^2.cycle/ft, so that S is in
#: in^2/(cycle/ft).
THESIS_TABLE_2_3 = {
    "A_c": 0.3e-4,      # [in^2 cycle/ft]
    "phi_1c": 7.1e-3,   # [cycles/ft]
    "phi_2c": 4.0e-2,   # [cycles/ft]
    "A_a": 0.3e-4,      # [in^2 cycle/ft]
    "phi_1a": 10.0e-3,  # [cycles/ft]
    "phi_2a": 5.6e-2,   # [cycles/ft]
}

#: FRA SI form (Garg & Dukkipati, "Dynamics of Railway Vehicle Systems",
#: 1984; the table as reproduced in e.g. Zhai, "Vehicle-Track Coupled
#: Dynamics").  k [-], Omega_c [rad/m] (= 2 pi * 0.04 cycles/ft).
FRA_K = 0.25
FRA_OMEGA_C = 0.8245
#: Alignment roughness A_a per FRA class 1..6 [cm^2 rad/m].
FRA_A_ALIGNMENT = {1: 3.3634, 2: 1.2107, 3: 0.4128, 4: 0.3027, 5: 0.0762, 6: 0.0339}
#: Vertical roughness A_v per FRA class 1..6 [cm^2 rad/m] (used for cross-level).
FRA_A_VERTICAL = {1: 1.2107, 2: 1.0181, 3: 0.6816, 4: 0.5376, 5: 0.2095, 6: 0.0339}
#: Cross-level break frequency Omega_s per class [rad/m].  Class 6 (0.4380)
#: is the value given in the project brief; classes 1-5 are the values of the
#: commonly reproduced table as recalled, NOT verified against a primary
#: source here.
FRA_OMEGA_S = {1: 0.6046, 2: 0.9308, 3: 0.8520, 4: 1.1312, 5: 0.8209, 6: 0.4380}

SOURCES = ("thesis",) + tuple(f"fra{c}" for c in range(1, 7))
_QUANTITIES = ("half_difference", "difference")
_CM2_TO_M2 = 1e-4


# --------------------------------------------------------------------------
# thesis PSDs (imperial) and SI wrappers
# --------------------------------------------------------------------------

def thesis_crosslevel_psd(phi):
    """Cross-level PSD, Li, thesis, Eq. (2-35) with Table 2.3.

    ``S_c = A_c phi_2c^2 / ((phi^2 + phi_1c^2) (phi^2 + phi_2c^2))``.

    The extracted Eq. (2-35) reads ``(phi + phi_2c^2)`` in the denominator;
    that is dimensionally inconsistent (cycles/ft + (cycles/ft)^2), so it is
    taken as ``(phi^2 + phi_2c^2)``, the standard FRA form.

    Parameters
    ----------
    phi : array_like
        Spatial frequency [cycles/ft].

    Returns
    -------
    S : ndarray
        One-sided PSD of the FRA cross-level (rail height difference, see the
        module notes) [in^2/(cycle/ft)].
    """
    p = THESIS_TABLE_2_3
    phi = np.asarray(phi, dtype=float)
    # (phi^2 + phi_2c^2), not the extracted (phi + phi_2c^2): dimensional consistency
    return p["A_c"] * p["phi_2c"] ** 2 / (
        (phi ** 2 + p["phi_1c"] ** 2) * (phi ** 2 + p["phi_2c"] ** 2))


def thesis_alignment_psd(phi):
    """Alignment PSD, Li, thesis, Eq. (2-36) with Table 2.3.

    ``S_a = A_a phi_2a^2 (phi^2 + phi_1a^2) / (phi^4 (phi^2 + phi_2a^2))``.

    Parameters
    ----------
    phi : array_like
        Spatial frequency [cycles/ft], > 0.

    Returns
    -------
    S : ndarray
        One-sided PSD of the alignment y_a [in^2/(cycle/ft)].
    """
    p = THESIS_TABLE_2_3
    phi = np.asarray(phi, dtype=float)
    return p["A_a"] * p["phi_2a"] ** 2 * (phi ** 2 + p["phi_1a"] ** 2) / (
        phi ** 4 * (phi ** 2 + p["phi_2a"] ** 2))


def _imperial_to_si(psd_imperial, n):
    n = np.asarray(n, dtype=float)
    return psd_imperial(n / FT_PER_M) * M_PER_IN ** 2 / FT_PER_M


def thesis_alignment_psd_si(n):
    """Li, thesis, Eq. (2-36) in SI units.

    Parameters
    ----------
    n : array_like
        Spatial frequency [cycles/m].

    Returns
    -------
    S : ndarray
        One-sided alignment PSD [m^2/(cycles/m)],
        ``S(n / 3.28084) * 0.0254^2 / 3.28084``.
    """
    return _imperial_to_si(thesis_alignment_psd, n)


def thesis_crosslevel_psd_si(n):
    """Li, thesis, Eq. (2-35) in SI units (rail height difference, see notes).

    Parameters
    ----------
    n : array_like
        Spatial frequency [cycles/m].

    Returns
    -------
    S : ndarray
        One-sided PSD of the rail height difference [m^2/(cycles/m)].
    """
    return _imperial_to_si(thesis_crosslevel_psd, n)


# --------------------------------------------------------------------------
# FRA SI form
# --------------------------------------------------------------------------

def _check_class(track_class):
    if track_class not in FRA_A_ALIGNMENT or isinstance(track_class, bool):
        raise ParameterError(
            f"FRA track class must be one of 1..6, got {track_class!r}")


def fra_alignment_psd(omega, track_class):
    """FRA alignment PSD in SI form.

    ``S_a(Omega) = k A_a Omega_c^2 / (Omega^2 (Omega^2 + Omega_c^2))`` with
    k = 0.25, Omega_c = 0.8245 rad/m and A_a from :data:`FRA_A_ALIGNMENT`
    (Garg & Dukkipati 1984; class 6 A_a = 0.0339 cm^2 rad/m), converted from
    cm^2 to m^2.

    Parameters
    ----------
    omega : array_like
        Angular spatial frequency Omega [rad/m], > 0.
    track_class : int
        FRA class 1..6.

    Returns
    -------
    S : ndarray
        One-sided alignment PSD [m^2/(rad/m)].
    """
    _check_class(track_class)
    om = np.asarray(omega, dtype=float)
    wc2 = FRA_OMEGA_C ** 2
    return _CM2_TO_M2 * FRA_K * FRA_A_ALIGNMENT[track_class] * wc2 / (
        om ** 2 * (om ** 2 + wc2))


def fra_crosslevel_psd(omega, track_class):
    """FRA cross-level PSD in SI form (rail height difference).

    ``S_c(Omega) = 4 k A_v Omega_c^2 / ((Omega^2 + Omega_c^2)(Omega^2 + Omega_s^2))``
    with k = 0.25, Omega_c = 0.8245 rad/m, A_v from :data:`FRA_A_VERTICAL`
    and Omega_s from :data:`FRA_OMEGA_S` (class 6: A_v = 0.0339 cm^2 rad/m,
    Omega_s = 0.4380 rad/m), converted from cm^2 to m^2.  Read here as the
    PSD of the height difference of the rails ``z_rR - z_rL`` [m] (see the
    module notes; the source form is ambiguous about this).

    Parameters
    ----------
    omega : array_like
        Angular spatial frequency Omega [rad/m].
    track_class : int
        FRA class 1..6.

    Returns
    -------
    S : ndarray
        One-sided PSD of the rail height difference [m^2/(rad/m)].
    """
    _check_class(track_class)
    om = np.asarray(omega, dtype=float)
    wc2 = FRA_OMEGA_C ** 2
    ws2 = FRA_OMEGA_S[track_class] ** 2
    return _CM2_TO_M2 * 4.0 * FRA_K * FRA_A_VERTICAL[track_class] * wc2 / (
        (om ** 2 + wc2) * (om ** 2 + ws2))


# --------------------------------------------------------------------------
# common representation
# --------------------------------------------------------------------------

def _parse_source(source):
    if not isinstance(source, str) or source not in SOURCES:
        raise ParameterError(
            f"unknown irregularity source {source!r}; expected one of {', '.join(SOURCES)}")
    return None if source == "thesis" else int(source[3:])


def alignment_psd(n, source):
    """Alignment PSD in the common representation.

    Parameters
    ----------
    n : array_like
        Spatial frequency [cycles/m], > 0.
    source : str
        ``"thesis"`` (Li, thesis, Eq. (2-36)) or ``"fra1"`` .. ``"fra6"``.

    Returns
    -------
    S : ndarray
        One-sided PSD of y_a [m^2/(cycles/m)].

    Raises
    ------
    ParameterError
        For an unknown source.
    """
    cls = _parse_source(source)
    n = np.asarray(n, dtype=float)
    if cls is None:
        return thesis_alignment_psd_si(n)
    return 2.0 * np.pi * fra_alignment_psd(2.0 * np.pi * n, cls)


def crosslevel_psd(n, source, quantity="half_difference"):
    """Cross-level PSD in the common representation.

    Parameters
    ----------
    n : array_like
        Spatial frequency [cycles/m].
    source : str
        ``"thesis"`` (Li, thesis, Eq. (2-35)) or ``"fra1"`` .. ``"fra6"``.
    quantity : str
        ``"half_difference"`` (default): PSD of the thesis's
        ``z_c = (z_rR - z_rL)/2`` (Li, thesis, Eq. (1-3)), i.e. the source
        formula / 4.  ``"difference"``: PSD of ``z_rR - z_rL`` (the source
        formula itself).  See the module notes on this reading.

    Returns
    -------
    S : ndarray
        One-sided PSD [m^2/(cycles/m)].

    Raises
    ------
    ParameterError
        For an unknown source or quantity.
    """
    cls = _parse_source(source)
    if quantity not in _QUANTITIES:
        raise ParameterError(
            f"unknown cross-level quantity {quantity!r}; expected one of "
            f"{', '.join(_QUANTITIES)}")
    n = np.asarray(n, dtype=float)
    if cls is None:
        s_dz = thesis_crosslevel_psd_si(n)
    else:
        s_dz = 2.0 * np.pi * fra_crosslevel_psd(2.0 * np.pi * n, cls)
    return s_dz / 4.0 if quantity == "half_difference" else s_dz


def temporal_psd(psd, f, v):
    """Temporal PSD seen at speed v, Li, thesis, Eq. (2-37), (2-38).

    Parameters
    ----------
    psd : callable
        Spatial PSD ``S(n)`` [m^2/(cycles/m)] of n [cycles/m].
    f : array_like
        Temporal frequency [Hz].
    v : float
        Speed [m/s], > 0.

    Returns
    -------
    S_f : ndarray
        One-sided temporal PSD ``S(f/v)/v`` [m^2/Hz].
    """
    return psd(np.asarray(f, dtype=float) / v) / v


def psd_variance(psd, n_min, n_max):
    """Integral of a PSD over a band (the variance it predicts).

    Parameters
    ----------
    psd : callable
        ``S(n)`` [m^2/(cycles/m)].
    n_min, n_max : float
        Band limits [cycles/m], 0 < n_min < n_max.

    Returns
    -------
    variance : float
        ``int_{n_min}^{n_max} S(n) dn`` [m^2] (adaptive quadrature in log n).
    """
    from scipy import integrate

    def g(u):
        n = np.exp(u)
        return float(psd(n)) * n

    val, _ = integrate.quad(g, np.log(n_min), np.log(n_max), limit=200,
                            epsabs=0.0, epsrel=1e-10)
    return val


# --------------------------------------------------------------------------
# synthesis
# --------------------------------------------------------------------------

def _check_band(n_min, n_max, n_components, spacing):
    problems = []
    if not (np.isfinite(n_min) and n_min > 0):
        problems.append(f"n_min must be > 0 [cycles/m], got {n_min!r}")
    if not (np.isfinite(n_max) and n_max > n_min):
        problems.append(f"n_max must be finite and > n_min [cycles/m], got {n_max!r}")
    if not isinstance(n_components, (int, np.integer)) or n_components < 1:
        problems.append(f"n_components must be a positive integer, got {n_components!r}")
    if spacing not in ("log", "linear"):
        problems.append(f"spacing must be 'log' or 'linear', got {spacing!r}")
    if problems:
        raise ValueError("; ".join(problems))


@dataclass(frozen=True, eq=False)
class SpectralSeries:
    """A synthesised irregularity: a sum of cosines, optionally tabulated.

    ``u(s) = sum_k a_k cos(2 pi n_k s + theta_k)``.

    Parameters
    ----------
    frequencies : ndarray
        n_k [cycles/m].
    amplitudes : ndarray
        a_k [m].
    phases : ndarray
        theta_k [rad].
    grid_start : float or None
        First grid abscissa [m] of the optional table.
    grid_step : float or None
        Grid spacing h [m]; grid points are ``grid_start + j h``.
    grid_values : ndarray or None
        u at the grid points [m] (exact cosine sums).

    Notes
    -----
    ``series(s)`` interpolates the table linearly inside it (error at most
    ``h^2/8 sum_k a_k (2 pi n_k)^2``, a few tenths of a percent of the
    shortest wave's amplitude for h = 0.05 m, 1.5 m wavelength) and falls
    back to the exact direct sum outside it; :meth:`evaluate_direct` always
    sums the cosines.
    """

    frequencies: np.ndarray
    amplitudes: np.ndarray
    phases: np.ndarray
    grid_start: Optional[float] = None
    grid_step: Optional[float] = None
    grid_values: Optional[np.ndarray] = None

    @classmethod
    def from_psd(cls, psd: Callable, seed, n_min, n_max, n_components=2000,
                 spacing="log"):
        """Draw the components of a random realisation of a PSD.

        Bins: ``n_components`` equal bins in log n (``spacing="log"``, default;
        resolves the red low-frequency end) or in n (``"linear"``) spanning
        ``[n_min, n_max]``; bin edges ``e_j = e_0 + j h`` (in log n or n).
        In bin k the frequency is ``n_k = lo_k + U_k (hi_k - lo_k)`` (uniform
        jitter U_k, avoids periodicity), the amplitude
        ``a_k = sqrt(2 S(n_k) dn_k)`` and the phase ``theta_k`` uniform in
        [0, 2 pi).  Random numbers: ``rng = numpy.random.default_rng(seed)``;
        first ``rng.random(N)`` for the jitters, then ``rng.uniform(0, 2 pi, N)``
        for the phases.

        Parameters
        ----------
        psd : callable
            One-sided ``S(n)`` [m^2/(cycles/m)] of n [cycles/m].
        seed : int or numpy.random.SeedSequence
            Seed for ``numpy.random.default_rng``.
        n_min, n_max : float
            Band [cycles/m].
        n_components : int
            Number of cosines.
        spacing : {"log", "linear"}
            Bin spacing.

        Returns
        -------
        series : SpectralSeries
        """
        _check_band(n_min, n_max, n_components, spacing)
        rng = np.random.default_rng(seed)
        j = np.arange(n_components + 1)
        if spacing == "log":
            u0 = np.log(n_min)
            h = (np.log(n_max) - u0) / n_components
            edges = np.exp(u0 + j * h)
            edges[0], edges[-1] = n_min, n_max
        else:
            h = (n_max - n_min) / n_components
            edges = n_min + j * h
            edges[-1] = n_max
        lo, hi = edges[:-1], edges[1:]
        dn = hi - lo
        jitter = rng.random(n_components)
        phases = rng.uniform(0.0, 2.0 * np.pi, n_components)
        freqs = lo + jitter * dn
        amps = np.sqrt(2.0 * np.asarray(psd(freqs), dtype=float) * dn)
        for arr in (freqs, amps, phases):
            arr.setflags(write=False)
        return cls(freqs, amps, phases)

    @property
    def variance(self) -> float:
        """Variance of the realisation over an infinite record, sum a_k^2/2 [m^2]."""
        return float(np.sum(self.amplitudes ** 2) / 2.0)

    def evaluate_direct(self, s, chunk=2048):
        """Exact cosine sum at arc lengths s.

        Parameters
        ----------
        s : array_like
            Arc length [m].
        chunk : int
            Points summed per block (memory bound).

        Returns
        -------
        u : ndarray
            Irregularity [m], same shape as s.
        """
        s = np.asarray(s, dtype=float)
        flat = s.ravel()
        out = np.empty(flat.shape)
        w = 2.0 * np.pi * self.frequencies
        for i0 in range(0, flat.size, chunk):
            seg = flat[i0:i0 + chunk]
            out[i0:i0 + chunk] = self.amplitudes @ np.cos(
                np.outer(w, seg) + self.phases[:, None])
        out = out.reshape(s.shape)
        return out[()] if out.ndim == 0 else out

    def __call__(self, s):
        """Evaluate the irregularity (table if available, else direct sum).

        Parameters
        ----------
        s : array_like
            Arc length [m].

        Returns
        -------
        u : ndarray
            Irregularity [m], same shape as s.
        """
        if self.grid_values is None:
            return self.evaluate_direct(s)
        s = np.asarray(s, dtype=float)
        n = self.grid_values.size
        pos = (s - self.grid_start) / self.grid_step
        inside = (pos >= 0.0) & (pos <= n - 1)
        if np.all(inside):
            j = np.minimum(pos.astype(np.intp), n - 2)
            t = pos - j
            out = self.grid_values[j] * (1.0 - t) + self.grid_values[j + 1] * t
        else:
            out = np.asarray(self.evaluate_direct(s), dtype=float).copy()
            if np.any(inside):
                p = pos[inside]
                j = np.minimum(p.astype(np.intp), n - 2)
                t = p - j
                out[inside] = self.grid_values[j] * (1.0 - t) + self.grid_values[j + 1] * t
        return out[()] if np.ndim(out) == 0 else out

    def tabulate(self, s_start, s_end, step=0.05, block=256):
        """Exact cosine sums on the grid ``s_start + j step`` covering [s_start, s_end].

        Uses blocked complex products: value at ``s_b + m h`` is
        ``Re sum_k a_k exp(i(w_k s_b + theta_k)) exp(i w_k m h)``, with both
        exponentials computed directly (no recurrence, no error growth), as a
        single matrix product per group of blocks.

        Parameters
        ----------
        s_start, s_end : float
            Range [m].
        step : float
            Grid spacing h [m], > 0.
        block : int
            Block length of the product.

        Returns
        -------
        s_grid, values : ndarray
            Grid abscissae [m] and irregularity [m].
        """
        if not (step > 0 and s_end > s_start):
            raise ValueError(f"need step > 0 and s_end > s_start, got step={step!r}, "
                             f"range=({s_start!r}, {s_end!r})")
        n_pts = int(np.ceil((s_end - s_start) / step - 1e-9)) + 1
        s_grid = s_start + np.arange(n_pts) * step
        w = 2.0 * np.pi * self.frequencies
        m = np.arange(block) * step
        p_mat = np.exp(1j * np.outer(m, w))                        # (block, K)
        n_blocks = -(-n_pts // block)
        values = np.empty(n_blocks * block)
        group = 256
        for g0 in range(0, n_blocks, group):
            jb = np.arange(g0, min(g0 + group, n_blocks))
            s_b = s_start + (jb * block) * step
            w_mat = self.amplitudes[:, None] * np.exp(
                1j * (np.outer(w, s_b) + self.phases[:, None]))   # (K, nb)
            out = (p_mat @ w_mat).real                              # (block, nb)
            values[g0 * block:(g0 + jb.size) * block] = out.T.ravel()
        return s_grid, values[:n_pts]

    def with_grid(self, s_start, s_end, step=0.05):
        """Copy of this series with a table for fast evaluation.

        Parameters
        ----------
        s_start, s_end : float
            Range covered by the table [m] (e.g. the route plus the vehicle
            length on both sides).
        step : float
            Grid spacing [m].

        Returns
        -------
        series : SpectralSeries
        """
        s_grid, values = self.tabulate(s_start, s_end, step)
        values.setflags(write=False)
        return SpectralSeries(self.frequencies, self.amplitudes, self.phases,
                              float(s_start), float(step), values)


def synthesise_irregularity(psd, s, seed, n_min, n_max, n_components=2000,
                            spacing="log"):
    """Random realisation of a PSD at arc lengths s (sum of cosines).

    See :meth:`SpectralSeries.from_psd` for the construction; deterministic
    (bit-identical) for a given seed, band and s.

    Parameters
    ----------
    psd : callable
        One-sided ``S(n)`` [m^2/(cycles/m)] of n [cycles/m].
    s : array_like
        Arc lengths [m].
    seed : int or numpy.random.SeedSequence
        Seed for ``numpy.random.default_rng``.
    n_min, n_max : float
        Band [cycles/m].
    n_components : int
        Number of cosines.
    spacing : {"log", "linear"}
        Frequency-bin spacing.

    Returns
    -------
    u : ndarray
        Irregularity [m] at s.
    """
    series = SpectralSeries.from_psd(psd, seed, n_min, n_max, n_components, spacing)
    return series.evaluate_direct(s)


@dataclass(frozen=True, eq=False)
class IrregularityField:
    """Alignment and cross-level irregularities of one track, ready to evaluate.

    Parameters
    ----------
    alignment : SpectralSeries
        y_a(s) [m].
    crosslevel : SpectralSeries
        z_c(s) [m] (half rail height difference by default, see
        :func:`crosslevel_psd`).
    source : str
        Source name it was built from (informative).
    seed : int or None
        Seed it was built from (informative).
    band : tuple of float
        (n_min, n_max) [cycles/m] (informative).

    Notes
    -----
    Build with :meth:`from_source`.  ``field.alignment(s)`` and
    ``field.crosslevel(s)`` are vectorised; ``field(s)`` returns both.
    Evaluation: direct cosine sums (exact; ~0.15 ms for 4 points and 2000
    components) or, after :meth:`with_grid`, linear interpolation in a
    precomputed table (~10 microseconds for 4 points; 0.1 s per channel to
    build for 1.25 km at 0.05 m) with exact fallback outside it.
    """

    alignment: SpectralSeries
    crosslevel: SpectralSeries
    source: str = ""
    seed: Optional[int] = None
    band: Tuple[float, float] = DEFAULT_BAND

    @classmethod
    def from_source(cls, source, seed, band=DEFAULT_BAND, n_components=2000,
                    spacing="log", crosslevel_quantity="half_difference",
                    grid=None):
        """Build the field from a named source.

        The two channels use independent streams:
        ``SeedSequence(seed, spawn_key=(0,))`` for alignment and
        ``spawn_key=(1,)`` for cross-level.

        Parameters
        ----------
        source : str
            ``"thesis"`` or ``"fra1"`` .. ``"fra6"``.
        seed : int
            Non-negative seed.
        band : tuple of float
            (n_min, n_max) [cycles/m]; default :data:`DEFAULT_BAND`
            (wavelengths 1.5 m .. 300 m).
        n_components : int
            Cosines per channel.
        spacing : {"log", "linear"}
            Frequency-bin spacing.
        crosslevel_quantity : {"half_difference", "difference"}
            See :func:`crosslevel_psd`.
        grid : tuple or None
            (s_start, s_end, step) [m] to tabulate both channels.

        Returns
        -------
        field : IrregularityField
        """
        _parse_source(source)
        crosslevel_psd(1.0, source, crosslevel_quantity)   # validates the quantity
        n_min, n_max = band
        ss_a = np.random.SeedSequence(seed, spawn_key=(0,))
        ss_c = np.random.SeedSequence(seed, spawn_key=(1,))
        ali = SpectralSeries.from_psd(lambda n: alignment_psd(n, source), ss_a,
                                      n_min, n_max, n_components, spacing)
        cro = SpectralSeries.from_psd(
            lambda n: crosslevel_psd(n, source, crosslevel_quantity), ss_c,
            n_min, n_max, n_components, spacing)
        out = cls(ali, cro, source, seed, (float(n_min), float(n_max)))
        if grid is not None:
            out = out.with_grid(*grid)
        return out

    def with_grid(self, s_start, s_end, step=0.05):
        """Copy with both channels tabulated.

        Parameters
        ----------
        s_start, s_end : float
            Range of the table [m].
        step : float
            Grid spacing [m]; grid points ``s_start + j step``.

        Returns
        -------
        field : IrregularityField
        """
        return IrregularityField(self.alignment.with_grid(s_start, s_end, step),
                                 self.crosslevel.with_grid(s_start, s_end, step),
                                 self.source, self.seed, self.band)

    def __call__(self, s):
        """Both channels.

        Parameters
        ----------
        s : array_like
            Arc length [m].

        Returns
        -------
        y_a, z_c : ndarray
            Alignment and cross-level [m].
        """
        return self.alignment(s), self.crosslevel(s)
