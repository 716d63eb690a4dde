"""Track geometry and irregularities for the perfect-steering vehicle toolkit.

Pure physics (numpy/scipy only).  Conventions: x forward, y left, z up,
yaw anticlockwise positive; curvature signed (+ = left); cant an angle [rad];
PSDs one-sided in m^2/(cycles/m) versus n [cycles/m].  See the module
docstrings of :mod:`track_fmu.geometry` and :mod:`track_fmu.irregularities`.
"""

from .geometry import (
                       CURVATURE_MATCH_RTOL,
                       ClothoidTransition,
                       CubicParabolaTransition,
                       Curve,
                       Route,
                       RouteError,
                       Section,
                       Straight,
                       cubic_parabola_end_radius,
                       cubic_parabola_y_L,
                       linearised_frame_offsets,
                       local_frame_offsets,
                       local_frame_rates,
                       route_problems,
)
from .irregularities import (
                       DEFAULT_BAND,
                       FRA_A_ALIGNMENT,
                       FRA_A_VERTICAL,
                       FRA_K,
                       FRA_OMEGA_C,
                       FRA_OMEGA_S,
                       SOURCES,
                       THESIS_TABLE_2_3,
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
from .routes import (
                       ROUTES,
                       default_route,
                       get_route,
                       reverse_curves_route,
                       route_from_dict,
                       route_to_dict,
                       thesis_transition_route,
)

__all__ = [
    # geometry
    "RouteError", "Section", "Straight", "CubicParabolaTransition",
    "ClothoidTransition", "Curve", "Route", "local_frame_offsets", "linearised_frame_offsets",
    "local_frame_rates", "cubic_parabola_end_radius", "cubic_parabola_y_L",
    "route_problems", "CURVATURE_MATCH_RTOL",
    # irregularities
    "thesis_alignment_psd", "thesis_crosslevel_psd",
    "thesis_alignment_psd_si", "thesis_crosslevel_psd_si", "fra_alignment_psd",
    "fra_crosslevel_psd", "alignment_psd", "crosslevel_psd", "temporal_psd",
    "psd_variance", "synthesise_irregularity", "SpectralSeries",
    "IrregularityField", "DEFAULT_BAND", "SOURCES", "THESIS_TABLE_2_3",
    "FRA_K", "FRA_OMEGA_C", "FRA_A_ALIGNMENT", "FRA_A_VERTICAL", "FRA_OMEGA_S",
    # routes
    "ROUTES", "get_route", "route_from_dict", "route_to_dict", "default_route",
    "thesis_transition_route", "reverse_curves_route",
]
