"""The track's output function: route geometry, local frames and irregularities versus time.

Pure numpy/scipy (no pythonfmu): the physics of the track FMU (track_fmu/track_slave.py), also used
directly by the monolithic reference simulation. Everything route-dependent the vehicle needs comes
from here; the vehicle knows no route.

The track is a pure function of time: the carbody centre runs at a constant
speed, ``s(t) = start_distance + speed * t`` (computed from t at every
communication point, never accumulated), and every output of the
:data:`bogie_core.contracts.TRACK` contract is evaluated at the bodies' own track
positions relative to the carbody:

====================  ==========================================
body                  longitudinal offset x from the carbody [m]
====================  ==========================================
w1 / w2 (leading)     +l0 + a / +l0 - a
w3 / w4 (trailing)    -l0 + a / -l0 - a
TL / TR (bogies)      +l0 / -l0
====================  ==========================================

Geometry (Li, thesis, §2.1): the local-frame offsets are the small-angle
(linear-model) ones of :func:`track_fmu.geometry.linearised_frame_offsets`,

- ``frame_yaw = theta(s + x) - theta(s)``  (x/R on a curve),
- ``frame_lateral = int_s^{s+x} (theta(u) - theta(s)) du``  (x^2/(2R) on a curve),

and their rates at ds/dt = v are the exact time derivatives of those forms
(Leibniz rule, theta' = kappa):

- ``frame_yaw_rate = v (kappa(s + x) - kappa(s))``,
- ``frame_lateral_rate = v (theta(s + x) - theta(s) - x kappa(s)) = v (frame_yaw - x kappa(s))``.

The irregularities are sampled at each wheelset's own distance ``s + x_w``, so
wheelset 4 sees what wheelset 1 saw ``2 (l0 + a) / v`` earlier.  They are
tabulated (``IrregularityField.with_grid``) in fixed chunks of
:data:`CHUNK_LENGTH` metres on one global 0.05 m grid, so a value depends on
the distance alone: whether the chunks were built eagerly at initialisation
(stop time known from ``fmi2SetupExperiment``) or lazily when first reached
(stop time not given) makes no difference to the results.
"""
from __future__ import annotations

import math

from bogie_core.contracts import BODIES_WITH_FRAMES, TRACK, resolve_choice
from bogie_core.errors import ParameterError
from bogie_core.names import SLOPE_PREFIX, VEHICLE_REAL_INPUTS, WHEELSETS

#: Irregularity source name meaning "perfect track" (outputs zero).
NO_IRREGULARITIES = "none"
#: Grid spacing of the irregularity tables [m].
IRREGULARITY_STEP = 0.05
#: Grid intervals per table chunk; a chunk covers [k C, (k+1) C] with C = CHUNK_LENGTH.
CHUNK_POINTS = 4096
CHUNK_LENGTH = CHUNK_POINTS * IRREGULARITY_STEP  # 204.8 m
FRAME_TABLE_STEP = 0.05  # [m] spacing of the tabulated local-frame geometry (FrameTable)
#: Irregularity components per channel (IrregularityField.from_source default).
N_COMPONENTS = 2000

PARAMETER_NAMES = tuple(v.name for v in TRACK if v.causality == "parameter")
OUTPUT_NAMES = tuple(v.name for v in TRACK if v.causality == "output")
#: The outputs that also go out as slopes over the coming step (first-order hold, issue 9).
SLOPED_OUTPUTS = VEHICLE_REAL_INPUTS


def body_offsets(l0: float, a: float) -> dict:
    """Longitudinal offset of each framed body from the carbody centre [m] (Li, thesis, Fig. 2.6)."""
    return {"w1": l0 + a, "w2": l0 - a, "w3": -l0 + a, "w4": -l0 - a, "TL": l0, "TR": -l0}


def parse_route(spec):
    """Route from the ``route`` parameter (:func:`track_fmu.routes.parse_route`).

    Raises
    ------
    ParameterError
        Naming the ``route`` parameter and every problem found.
    """
    from track_fmu.geometry import RouteError
    from track_fmu.routes import parse_route as route_from_spec

    try:
        return route_from_spec(spec)
    except RouteError as exc:
        raise ParameterError([f"parameter route: {p}" for p in exc.problems]) from None


def _short(text, n=80):
    return text if len(text) <= n else text[:n] + "..."


def _finite(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


class _ChunkedIrregularities:
    """Irregularity tables built chunk by chunk on one global grid (values depend on s only)."""

    def __init__(self, field, scale):
        self.field = field
        self.scale = float(scale)
        self.chunks = {}
        self.lead_in = None  # (s_start [m], length [m]) of the raised-cosine lead-in, or None

    def set_lead_in(self, s_start: float, length: float):
        """Irregularities rising from zero at arc length ``s_start`` to full size ``length`` [m] later, as
        (1 - cos(pi xi)) / 2 with xi = (s - s_start) / length in [0, 1] (zero behind ``s_start``); length 0: none."""
        self.lead_in = (float(s_start), float(length)) if length > 0 else None

    def chunk(self, k: int):
        f = self.chunks.get(k)
        if f is None:
            f = self.field.with_grid(k * CHUNK_LENGTH, (k + 1) * CHUNK_LENGTH, IRREGULARITY_STEP)
            self.chunks[k] = f
        return f

    def ensure(self, s_lo: float, s_hi: float):
        """Tabulate every chunk touching [s_lo, s_hi]."""
        for k in range(math.floor(s_lo / CHUNK_LENGTH), math.floor(s_hi / CHUNK_LENGTH) + 1):
            self.chunk(k)

    def __call__(self, s):
        import numpy as np

        s = np.asarray(s, dtype=float)
        keys = np.floor(s / CHUNK_LENGTH).astype(int)
        ali = np.empty_like(s)
        cro = np.empty_like(s)
        for k in np.unique(keys):
            m = keys == k
            f = self.chunk(int(k))
            ali[m] = f.alignment(s[m])
            cro[m] = f.crosslevel(s[m])
        if self.lead_in is None:
            return self.scale * ali, self.scale * cro
        s_start, length = self.lead_in
        weight = self.scale * 0.5 * (1.0 - np.cos(np.pi * np.clip((s - s_start) / length, 0.0, 1.0)))
        return weight * ali, weight * cro


class TrackModel:
    """Validated track parameters and the output function of the track FMU.

    Parameters
    ----------
    params : dict
        Values of the TRACK contract parameters by name (missing ones take the
        contract's start values).
    start_time : float
        Start of the run [s] (outputs must be valid there).
    stop_time : float or None
        End of the run [s] if known: the irregularity tables are then built for
        the whole run at once; otherwise chunk by chunk when first needed.

    Raises
    ------
    ParameterError
        Listing every invalid parameter.
    """

    def __init__(self, params: dict, start_time: float = 0.0, stop_time=None):
        p = {v.name: v.start for v in TRACK if v.causality == "parameter"}
        problems = [f"unknown parameter {k!r}; the track parameters are {', '.join(p)}"
                    for k in params if k not in p]
        p.update({k: v for k, v in params.items() if k in p})
        self.params = p
        for name in ("speed", "a", "l0", "min_wavelength", "max_wavelength", "g", "communication_step"):
            if not _finite(p[name]) or p[name] <= 0:
                problems.append(f"parameter {name}: must be a finite number > 0, got {p[name]!r}")
        for name in ("start_distance", "irregularity_scale", "preview_distance", "irregularity_lead_in"):
            if not _finite(p[name]):
                problems.append(f"parameter {name}: must be a finite number, got {p[name]!r}")
        for name in ("preview_distance", "irregularity_lead_in"):
            if _finite(p[name]) and p[name] < 0:
                problems.append(f"parameter {name}: must be >= 0, got {p[name]!r}")
        if _finite(p["a"]) and _finite(p["l0"]) and p["a"] > 0 and p["l0"] <= p["a"]:
            problems.append(f"parameter l0: half bogie-pivot distance must be > a = {p['a']!r}, got {p['l0']!r}")
        if (_finite(p["min_wavelength"]) and _finite(p["max_wavelength"]) and p["min_wavelength"] > 0
                and p["max_wavelength"] <= p["min_wavelength"]):
            problems.append(f"parameter max_wavelength: must be > min_wavelength = {p['min_wavelength']!r}, "
                            f"got {p['max_wavelength']!r}")
        if not _finite(start_time):
            problems.append(f"start time must be finite, got {start_time!r}")
        if stop_time is not None and not (_finite(stop_time) and stop_time >= start_time):
            stop_time = None  # a bogus stop time only disables the eager tabulation
        chosen = dict(p)  # the string choices as named by their number parameters (contracts.CHOICE_NUMBERS)
        for name in ("route", "irregularities"):
            chosen[name], problem = resolve_choice(p, name, TRACK)
            if problem:
                problems.append(problem)
        self.chosen = chosen
        try:
            self.route = parse_route(chosen["route"]) if chosen["route"] is not None else None
        except ParameterError as exc:
            problems.extend(exc.problems)
            self.route = None
        self.irregularities = (self._build_irregularities(chosen, problems)
                               if chosen["irregularities"] is not None else None)
        if problems:
            raise ParameterError(problems)

        self.speed = float(p["speed"])
        self.communication_step = float(p["communication_step"])
        self.start_distance = float(p["start_distance"])
        self.g = float(p["g"])
        import numpy as np

        offsets = body_offsets(float(p["l0"]), float(p["a"]))
        self.x_frames = np.array([offsets[b] for b in BODIES_WITH_FRAMES])
        self.x_wheelsets = np.array([offsets[w] for w in WHEELSETS])
        self.x_preview = offsets["w1"] + float(p["preview_distance"])
        # curvature points: carbody centre, the framed bodies, the preview point
        self._x_curv = np.concatenate(([0.0], self.x_frames, [self.x_preview]))
        self.start_time = float(start_time)
        self.stop_time = None if stop_time is None else float(stop_time)
        if self.irregularities is not None:
            self.irregularities.set_lead_in(self.distance(self.start_time) + self.x_wheelsets.max(),
                                            float(p["irregularity_lead_in"]))
            t_end = self.start_time if self.stop_time is None else self.stop_time
            self.irregularities.ensure(self.distance(self.start_time) + self.x_wheelsets.min(),
                                       self.distance(t_end) + self.x_wheelsets.max())
        # tabulated local-frame geometry over everything the run can reach (the exact quadrature form is
        # used outside the table); see track_fmu.geometry.FrameTable
        from track_fmu.geometry import FrameTable

        reach = float(np.abs(self._x_curv).max()) + 1.0
        s_lo = self.distance(self.start_time) - reach
        s_hi = max(self.route.length, self.distance(self.start_time)) + 1000.0
        if self.stop_time is not None:
            s_hi = max(s_hi, self.distance(self.stop_time) + reach)
        self.frames = FrameTable(self.route, s_lo, s_hi + reach, FRAME_TABLE_STEP)

    @staticmethod
    def _build_irregularities(p, problems):
        from track_fmu.irregularities import SOURCES, IrregularityField

        src = p["irregularities"]
        if src == NO_IRREGULARITIES:
            return None
        if src not in SOURCES:
            problems.append(f"parameter irregularities: unknown irregularity source {src!r}; expected "
                            f"{NO_IRREGULARITIES}, {', '.join(SOURCES)}")
            return None
        seed = p["seed"]
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            problems.append(f"parameter seed: must be an integer >= 0, got {seed!r}")
            return None
        lo, hi = p["min_wavelength"], p["max_wavelength"]
        if not (_finite(lo) and _finite(hi) and 0 < lo < hi) or not _finite(p["irregularity_scale"]):
            return None  # already reported
        try:
            field = IrregularityField.from_source(src, seed, band=(1.0 / hi, 1.0 / lo), n_components=N_COMPONENTS)
        except ValueError as exc:
            problems.append(f"parameter irregularities: {exc}")
            return None
        return _ChunkedIrregularities(field, p["irregularity_scale"])

    # ------------------------------------------------------------------------------------------
    def distance(self, t: float) -> float:
        """Arc length of the carbody centre at time t [m] (from t, never summed)."""
        return self.start_distance + self.speed * t

    def grid_steps_ahead(self, t_first: float, h: float, n_max: int) -> int:
        """How many grid times t_first + j*h (j = 0, 1, ...) are worth tabulating at once.

        At most ``n_max``, and no further than the stop time (when known) or, without one, than the time the
        carbody reaches the route's end: a large step (0.1 s) must not tabulate far past the run.

        Parameters
        ----------
        t_first : float
            First grid time [s].
        h : float
            Grid step [s] (> 0).
        n_max : int

        Returns
        -------
        int
            Between 1 and ``n_max``.
        """
        if self.stop_time is not None:
            t_last = self.stop_time
        else:
            t_last = self.start_time + (self.route.length - self.start_distance) / self.speed
        n = int(math.floor((t_last - t_first) / h * (1.0 + 1e-12) + 1e-9)) + 1
        return max(1, min(int(n_max), n))

    def outputs_batch(self, times) -> dict:
        """Every TRACK output but the slopes at many times at once: {name: ndarray}. Same values as
        :meth:`outputs`; the slopes: :meth:`outputs_on_grid`."""
        import numpy as np

        from track_fmu.geometry import linearised_frame_offsets

        route, v = self.route, self.speed
        t = np.asarray(times, dtype=float)
        s = self.start_distance + self.speed * t
        table = self.frames
        xc, xf = self._x_curv, self.x_frames
        if table.s[0] <= s.min() + xc.min() and s.max() + xc.max() <= table.s[-1]:
            kap = table.curvature(s[:, None] + xc[None, :])
            th_ref = table.heading(s)[:, None]
            th = table.heading(s[:, None] + xf[None, :])
            dpsi = th - th_ref
            dy = (table.heading_integral(s[:, None] + xf[None, :]) - table.heading_integral(s)[:, None]
                  - xf[None, :] * th_ref)
        else:  # beyond the table: the exact quadrature form, point by point
            kap = np.array([np.asarray(route.curvature(si + xc), dtype=float) for si in s])
            pairs = [linearised_frame_offsets(route, si, xf) for si in s]
            dpsi = np.array([p[0] for p in pairs])
            dy = np.array([p[1] for p in pairs])
        k0 = kap[:, 0]
        k_frames = kap[:, 1:1 + len(xf)]
        dpsi_dot = v * (k_frames - k0[:, None])
        dy_dot = v * (dpsi - xf[None, :] * k0[:, None])
        cant = np.asarray(route.cant(s), dtype=float)
        out = {"distance": s, "curvature": k0, "curvature_preview": kap[:, -1], "cant": cant,
               "cant_deficiency": v * v * k0 / self.g - cant}
        for i, w in enumerate(WHEELSETS):
            out[f"curvature_{w}"] = k_frames[:, i]
        for i, b in enumerate(BODIES_WITH_FRAMES):
            out[f"frame_yaw_{b}"] = dpsi[:, i]
            out[f"frame_lateral_{b}"] = dy[:, i]
            out[f"frame_yaw_rate_{b}"] = dpsi_dot[:, i]
            out[f"frame_lateral_rate_{b}"] = dy_dot[:, i]
        if self.irregularities is None:
            zeros = np.zeros_like(s)
            for w in WHEELSETS:
                out[f"alignment_{w}"] = out[f"crosslevel_{w}"] = zeros
        else:
            sw = s[:, None] + self.x_wheelsets[None, :]
            ali, cro = self.irregularities(sw.ravel())
            ali, cro = ali.reshape(sw.shape), cro.reshape(sw.shape)
            for i, w in enumerate(WHEELSETS):
                out[f"alignment_{w}"] = ali[:, i]
                out[f"crosslevel_{w}"] = cro[:, i]
        return out

    def outputs_on_grid(self, start_time: float, step: float, k0: int, n: int) -> dict:
        """Every TRACK output, slopes included, at the n grid times t_k = start_time + k step, k = k0..k0+n-1.

        The slope of an output u is (u(t_{k+1}) - u(t_k)) / step: the input of a first-order hold over the
        coming step of a fixed-step host (issue 9). Time is t0 + k h, never summed.

        Returns
        -------
        dict
            {name: ndarray (n,)}
        """
        import numpy as np

        ks = k0 + np.arange(n + 1)
        out = self.outputs_batch(start_time + ks * step)
        for name in SLOPED_OUTPUTS:
            out[SLOPE_PREFIX + name] = np.diff(out[name]) / step
        return {k: a[:n] for k, a in out.items()}

    def outputs(self, t: float, step: float | None = None) -> dict:
        """Every TRACK output at time t, by name (plain floats); slopes over ``step`` [s]
        (default the ``communication_step`` parameter)."""
        return {k: float(a[0]) for k, a in
                self.outputs_on_grid(t, self.communication_step if step is None else step, 0, 1).items()}

    def describe(self) -> str:
        p = self.chosen
        irr = ("none" if self.irregularities is None else
               f"{p['irregularities']} seed {p['seed']} x{p['irregularity_scale']:g}, wavelengths "
               f"{p['min_wavelength']:g}..{p['max_wavelength']:g} m, {len(self.irregularities.chunks)} "
               f"table chunk(s) of {CHUNK_LENGTH:g} m built")
        return (f"route {_short(str(p['route']), 40)} ({self.route.length:.1f} m), speed {self.speed:g} m/s, "
                f"start distance {self.start_distance:g} m, a {p['a']:g} m, l0 {p['l0']:g} m; irregularities: {irr}")


class GridOutputs:
    """The track outputs at the ends of a host's communication steps, tabulated in batches on its grid.

    The step ends are taken on the grid t = start + k*h (never current_time + h summed); the outputs are
    computed in batches of grid times (:attr:`FIRST_BATCH`, then doubling up to :attr:`BATCH`), bounded by
    the stop time and the route's end (:meth:`TrackModel.grid_steps_ahead`). A value depends only on its grid
    time, so a restored state reproduces the run bit for bit. The step size is never compared exactly (hosts
    step with h = t_next - t, whose last bits jitter, or sum t += h): a step end within
    :attr:`GRID_TOLERANCE` grid steps of a tabulated grid time takes that row. A new grid takes the step
    size when start + k*h is the step's end to a few ulps (a host that steps exactly: the same grid as
    before), else h = (t_end - start) / k (exact to an ulp of t_end / k; a jittered step size's error would
    grow k-fold). The slope outputs (first-order hold, issue 9) of a row are taken over the grid step to the
    next grid time, ``(u(t_{k+1}) - u(t_k)) / h`` (:meth:`TrackModel.outputs_on_grid`).

    Parameters
    ----------
    model : TrackModel
    """

    BATCH = 2000
    FIRST_BATCH = 50
    GRID_TOLERANCE = 1e-6

    def __init__(self, model):
        self.model = model
        self.cache = None

    def at_step_end(self, current_time: float, step_size: float):
        """(:data:`OUTPUT_NAMES`, their values in that order, the grid time [s]) at the end of the step from
        ``current_time``."""
        import numpy as np

        t_end = current_time + step_size
        start = self.model.start_time
        cache = self.cache
        if cache is not None:
            h = cache["h"]
            k = round((t_end - start) / h)
            if abs(start + k * h - t_end) <= self.GRID_TOLERANCE * h and cache["k0"] <= k < cache["k0"] + cache["n"]:
                return cache["names"], cache["rows"][k - cache["k0"]].tolist(), start + k * h
        k = round((t_end - start) / step_size)
        if k < 1:
            out = self.model.outputs(t_end, step_size)
            return OUTPUT_NAMES, [out[name] for name in OUTPUT_NAMES], t_end
        h = float(step_size)
        if abs(start + k * h - t_end) > 4.0 * math.ulp(max(abs(t_end), abs(start), h)):
            h = (t_end - start) / k  # a jittered or drifted step size: the grid's step from the step's end
        grown = 2 * cache["n"] if cache is not None and abs(cache["h"] - h) <= self.GRID_TOLERANCE * h else 0
        n = self.model.grid_steps_ahead(start + k * h, h, min(self.BATCH, max(self.FIRST_BATCH, grown)))
        batch = self.model.outputs_on_grid(start, h, k, n)  # the slopes over the grid step too (issue 9)
        self.cache = {"h": h, "k0": k, "n": n, "names": OUTPUT_NAMES,
                      "rows": np.column_stack([batch[name] for name in OUTPUT_NAMES])}
        return self.cache["names"], self.cache["rows"][0].tolist(), start + k * h
