"""The track's output function: route geometry, local frames and irregularities versus time.

Pure numpy/scipy (no pythonfmu): the physics of the track FMU (track_fmu/track_slave.py), also used
directly by the monolithic reference simulation. Everything route-dependent the vehicle needs comes
from here; the vehicle knows no route.
"""
from __future__ import annotations

import json
import math

from bogie_core.contracts import BODIES_WITH_FRAMES, TRACK
from bogie_core.errors import ParameterError
from bogie_core.names import SLOPE_PREFIX, VEHICLE_REAL_INPUTS

WHEELSETS = ("w1", "w2", "w3", "w4")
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

_PARAMETERS = tuple(v.name for v in TRACK if v.causality == "parameter")
_OUTPUTS = tuple(v.name for v in TRACK if v.causality == "output")
#: The outputs that also go out as slopes over the coming step (first-order hold, issue 9).
SLOPED_OUTPUTS = VEHICLE_REAL_INPUTS


def body_offsets(l0: float, a: float) -> dict:
    """Longitudinal offset of each framed body from the carbody centre [m] (Li, thesis, Fig. 2.6)."""
    return {"w1": l0 + a, "w2": l0 - a, "w3": -l0 + a, "w4": -l0 - a, "TL": l0, "TR": -l0}


def parse_route(spec):
    """Route from a name of :data:`track_fmu.routes.ROUTES` or a JSON ``{"sections": [...]}`` text.

    Raises
    ------
    ParameterError
        Naming the ``route`` parameter and every problem found.
    """
    from track_fmu.geometry import RouteError
    from track_fmu.routes import ROUTES, get_route, route_from_dict

    if not isinstance(spec, str):
        raise ParameterError([f"parameter route: must be a string, got {spec!r}"])
    text = spec.strip()
    if text.startswith("{") or text.startswith("["):
        try:
            d = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ParameterError([f"parameter route: invalid JSON ({exc.msg} at line {exc.lineno} "
                                   f"column {exc.colno}): {_short(text)}"]) from None
        try:
            return route_from_dict(d)
        except RouteError as exc:
            raise ParameterError([f"parameter route: {p}" for p in exc.problems]) from None
    if text in ROUTES:
        return get_route(text)
    raise ParameterError([f"parameter route: unknown route {spec!r}; known routes: "
                           f"{', '.join(sorted(ROUTES))}, or a JSON route {{\"sections\": [...]}}"])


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
        return self.scale * ali, self.scale * cro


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
        for name in ("start_distance", "irregularity_scale", "preview_distance"):
            if not _finite(p[name]):
                problems.append(f"parameter {name}: must be a finite number, got {p[name]!r}")
        if _finite(p["preview_distance"]) and p["preview_distance"] < 0:
            problems.append(f"parameter preview_distance: must be >= 0, got {p['preview_distance']!r}")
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
        try:
            self.route = parse_route(p["route"])
        except ParameterError as exc:
            problems.extend(exc.problems)
            self.route = None
        self.irregularities = self._build_irregularities(p, problems)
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

    def outputs_batch(self, times) -> dict:
        """Every TRACK output at many times at once: {name: ndarray}. Same values as :meth:`outputs`."""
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
        p = self.params
        irr = ("none" if self.irregularities is None else
               f"{p['irregularities']} seed {p['seed']} x{p['irregularity_scale']:g}, wavelengths "
               f"{p['min_wavelength']:g}..{p['max_wavelength']:g} m, {len(self.irregularities.chunks)} "
               f"table chunk(s) of {CHUNK_LENGTH:g} m built")
        return (f"route {_short(str(p['route']), 40)} ({self.route.length:.1f} m), speed {self.speed:g} m/s, "
                f"start distance {self.start_distance:g} m, a {p['a']:g} m, l0 {p['l0']:g} m; irregularities: {irr}")


