"""Physics tests of track_fmu.geometry and track_fmu.routes.

Every test compares with an analytic (or independently integrated) result and
states its tolerance and source.
"""

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import integrate

try:
    import track_fmu  # noqa: F401
except ImportError:  # pytest run from outside the project root
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from track_fmu import (
    ROUTES,
    ClothoidTransition,
    CubicParabolaTransition,
    Curve,
    Route,
    RouteError,
    Straight,
    cubic_parabola_end_radius,
    cubic_parabola_y_L,
    get_route,
    local_frame_offsets,
    local_frame_rates,
    route_from_dict,
    route_to_dict,
)

L_TH, YL_TH = 100.0, 5.7  # Li, thesis, §2.2 / Fig. 2.3


# ---------------------------------------------------------------- uniform curve
@pytest.mark.parametrize("direction", [1, -1])
def test_local_frames_on_uniform_curve(direction):
    # Uniform curve of radius R: body frame yaw x/R and versine R(1 - cos(x/R))
    # ~ x^2/(2R) toward the centre (Li, thesis, §2.1 Fig. 2.2; project README).
    R = 200.0
    route = Route([Curve(2000.0, R, direction=direction)])
    x = np.linspace(-10.0, 10.0, 41)
    x = x[x != 0.0]
    dpsi, dy = local_frame_offsets(route, 1000.0, x)
    # yaw: exactly x/R, tolerance 1e-6 relative (brief)
    np.testing.assert_allclose(dpsi, direction * x / R, rtol=1e-6, atol=0)
    # versine: exact planar value to 1e-9 relative
    np.testing.assert_allclose(dy, direction * R * (1 - np.cos(x / R)), rtol=1e-9, atol=0)
    # and the small-angle x^2/(2R) to 1e-6 relative once its known leading
    # correction factor (1 - x^2/(12 R^2)) (Taylor series of 1 - cos) is applied
    np.testing.assert_allclose(dy, direction * x**2 / (2 * R) * (1 - x**2 / (12 * R**2)),
                               rtol=1e-6, atol=0)
    # without the correction it is still within x^2/(12R^2) = 2.1e-4 at 10 m
    np.testing.assert_allclose(dy, direction * x**2 / (2 * R), rtol=2.2e-4)
    # on a uniform curve the relative frames do not move: rates are zero (<1e-12)
    rp, ry = local_frame_rates(route, 1000.0, x, 40.0)
    assert np.max(np.abs(rp)) < 1e-12 and np.max(np.abs(ry)) < 1e-12


def test_curve_position_is_a_circle():
    # Every point of a curve lies at distance R from the centre (0, R) (geometry),
    # tolerance 1e-9 m.
    R = 305.0
    route = Route([Curve(1500.0, R)])
    s = np.linspace(0, 1500, 301)
    X, Y = route.position(s)
    np.testing.assert_allclose(np.hypot(X, Y - R), R, atol=1e-9)
    np.testing.assert_allclose(route.heading(s), s / R, rtol=1e-14, atol=1e-15)


# ---------------------------------------------------------------- cubic parabola
def test_cubic_parabola_end_radius_matches_thesis():
    # Li, thesis, §2.2: L = 100 m, y_L = 5.7 m gives R = 305 m; Eq. (2-9) at x = L.
    r = cubic_parabola_end_radius(L_TH, YL_TH)
    expected = 1.0 / (6 * YL_TH / L_TH**2 / (1 + 9 * YL_TH**2 / L_TH**2) ** 1.5)
    assert r == pytest.approx(expected, rel=1e-14)
    assert r == pytest.approx(305.0, abs=0.5)  # thesis rounds to 305 m
    # y_L solved from the radius inverts Eq. (2-9) (tolerance 1e-10 relative)
    assert cubic_parabola_y_L(L_TH, r) == pytest.approx(YL_TH, rel=1e-10)
    tr = CubicParabolaTransition(L_TH, end_radius=r)
    assert tr.y_L_actual == pytest.approx(YL_TH, rel=1e-10)


def test_cubic_parabola_geometry_against_eq_2_6_to_2_9():
    # Route starting with the thesis transition: at abscissa x the track point is
    # (x, y_L x^3/L^3) (Eq. 2-6, our y to the left), heading atan(3 y_L x^2/L^3)
    # (exact form of Eq. 2-8) and curvature Eq. (2-9).  The arc length to x is the
    # length integral, computed independently with scipy quad.  Tolerance 1e-9.
    tr = CubicParabolaTransition(L_TH, direction=1, y_L=YL_TH)
    route = Route([Straight(50.0), tr, Curve(100.0, tr.end_radius_actual)])
    xs = np.array([1.0, 10.0, 37.5, 50.0, 80.0, 100.0])
    slope = lambda x: 3 * YL_TH * x**2 / L_TH**3
    arc = np.array([integrate.quad(lambda u: np.sqrt(1 + slope(u) ** 2), 0, x,
                                   epsabs=0, epsrel=1e-13)[0] for x in xs])
    s = 50.0 + arc
    X, Y = route.position(s)
    np.testing.assert_allclose(X, 50.0 + xs, rtol=0, atol=1e-9)
    np.testing.assert_allclose(Y, YL_TH * xs**3 / L_TH**3, rtol=0, atol=1e-9)
    np.testing.assert_allclose(route.heading(s), np.arctan(slope(xs)), rtol=1e-10)
    kappa = 6 * YL_TH * xs / L_TH**3 / (1 + 9 * YL_TH**2 * xs**4 / L_TH**6) ** 1.5
    np.testing.assert_allclose(route.curvature(s), kappa, rtol=1e-10)
    assert tr.arc_length == pytest.approx(arc[-1], rel=1e-12)
    # small-angle Eq. (2-8) agrees to O(psi^3): |atan(p) - p| <= p^3/3
    p = slope(xs)
    assert np.all(np.abs(route.heading(s) - p) <= p**3 / 3 + 1e-15)


def test_heading_is_integral_of_curvature_everywhere():
    # psi(s) = int kappa ds (definition); independent quadrature of the curvature
    # over every route, tolerance 1e-9 rad.
    for name in ROUTES:
        route = get_route(name)
        edges = route.starts
        s_eval = np.linspace(0, route.length + 20, 57)
        for s in s_eval:
            pieces = [e for e in edges if e < s] + [s]
            val = sum(integrate.quad(lambda u: float(route.curvature(u)), a, b,
                                     epsabs=1e-13, epsrel=1e-12)[0]
                      for a, b in zip(pieces[:-1], pieces[1:]))
            assert float(route.heading(s)) == pytest.approx(val, abs=1e-9), (name, s)


def test_position_is_integral_of_heading():
    # dP/ds = (cos psi, sin psi) (definition of arc length): integrate the heading
    # independently with quad section by section, tolerance 1e-8 m.
    for name in ROUTES:
        route = get_route(name)
        X = Y = 0.0
        for a, b in zip(route.starts[:-1], route.starts[1:]):
            X += integrate.quad(lambda u: np.cos(float(route.heading(u))), a, b,
                                epsabs=1e-13, epsrel=1e-13)[0]
            Y += integrate.quad(lambda u: np.sin(float(route.heading(u))), a, b,
                                epsabs=1e-13, epsrel=1e-13)[0]
            Xr, Yr = route.position(b)
            assert (float(Xr), float(Yr)) == pytest.approx((X, Y), abs=1e-8), name


def test_exit_transition_is_mirror_image():
    # The default route is symmetric about the middle of its curve (entry and exit
    # transitions are mirror images): curvature and cant even, relative yaw odd,
    # lateral offset even about the midpoint.  Tolerance 1e-10.
    route = get_route("default")
    s_mid = route.starts[2] + route.sections[2].arc_length / 2
    u = np.linspace(0, 200 + route.sections[1].arc_length + 50, 97)
    np.testing.assert_allclose(route.curvature(s_mid + u), route.curvature(s_mid - u),
                               rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(route.cant(s_mid + u), route.cant(s_mid - u),
                               rtol=1e-10, atol=1e-14)
    dpsi_p, dy_p = local_frame_offsets(route, s_mid, u)
    dpsi_m, dy_m = local_frame_offsets(route, s_mid, -u)
    np.testing.assert_allclose(dpsi_p, -dpsi_m, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(dy_p, dy_m, rtol=1e-10, atol=1e-9)
    # total heading change: two transitions atan(3 y_L/L) + curve 400/R
    R = route.sections[2].radius
    assert route.final_heading == pytest.approx(2 * np.arctan(3 * YL_TH / L_TH) + 400 / R,
                                                rel=1e-13)


# ---------------------------------------------------------------- clothoid
def test_clothoid_curvature_linear_and_fresnel_position():
    # Clothoid: kappa = w/(R S), psi = w^2/(2 R S) (definition); end position is
    # int_0^S (cos, sin)(psi) dw, integrated independently.  Tolerances 1e-12 / 1e-9 m.
    R, S = 600.0, 60.0
    route = Route([ClothoidTransition(S, R), Curve(100.0, R)])
    w = np.linspace(0, S, 13)
    np.testing.assert_allclose(route.curvature(w), w / (R * S), rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(route.heading(w), w**2 / (2 * R * S), rtol=1e-12, atol=1e-18)
    xe = integrate.quad(lambda t: np.cos(t**2 / (2 * R * S)), 0, S, epsrel=1e-14)[0]
    ye = integrate.quad(lambda t: np.sin(t**2 / (2 * R * S)), 0, S, epsrel=1e-14)[0]
    X, Y = route.position(S)
    assert (float(X), float(Y)) == pytest.approx((xe, ye), abs=1e-9)


def test_right_hand_and_reverse_curves():
    # direction -1: negative curvature, heading decreasing, body frames displaced
    # to -y (centre of curvature at -y).  Reverse curves: curvature changes sign
    # continuously at the inflection point (Li-style reverse curve), atol 1e-15.
    route = get_route("reverse-curves")
    k = route.curvature(np.array([route.starts[2] + 1, route.starts[5] + 1]))
    assert k[0] == pytest.approx(1 / 600) and k[1] == pytest.approx(-1 / 600)
    s_infl = route.starts[4]
    assert abs(route.curvature(s_infl)) < 1e-15
    assert abs(route.curvature(s_infl - 1e-9)) < 1e-12
    assert abs(route.cant(s_infl)) < 1e-15
    dpsi, dy = local_frame_offsets(route, route.starts[5] + 100, np.array([10.0]))
    assert dpsi[0] == pytest.approx(-10 / 600, rel=1e-9)
    assert dy[0] == pytest.approx(-600 * (1 - np.cos(10 / 600)), rel=1e-9)
    # the cant of the right-hand curve is signed like its curvature
    assert route.cant(route.starts[5] + 1) == pytest.approx(-0.05, rel=1e-12)


# ---------------------------------------------------------------- cant, ends
def test_cant_ramps_linearly_on_transitions():
    # Cant ramps linearly in arc length over the transition from 0 to the curve's
    # cant (brief), tolerance 1e-12 rad.
    route = get_route("default")
    tr = route.sections[1]
    s0 = route.starts[1]
    w = np.linspace(0, tr.arc_length, 11)
    np.testing.assert_allclose(route.cant(s0 + w), 0.1 * w / tr.arc_length,
                               rtol=1e-12, atol=1e-15)
    assert route.cant(route.starts[2] + 200) == pytest.approx(0.1, rel=1e-15)
    s3 = route.starts[3]
    np.testing.assert_allclose(route.cant(s3 + w), 0.1 * (1 - w / tr.arc_length),
                               rtol=1e-12, atol=1e-15)
    # cant deficiency Eq. (1-2): v^2/(gR) - phi_r on the curve
    R = route.sections[2].radius
    assert route.cant_deficiency(route.starts[2] + 10, 30.0, 9.81) == pytest.approx(
        900 / (9.81 * R) - 0.1, rel=1e-12)


def test_beyond_end_continues_straight_and_before_start():
    # Documented extension: past the end the track is straight with the final
    # heading; before 0 straight along +x.  Tolerance 1e-9 m.
    route = get_route("default")
    L = route.length
    d = np.array([0.0, 10.0, 250.0])
    X0, Y0 = route.position(L)
    X, Y = route.position(L + d)
    psi = route.final_heading
    np.testing.assert_allclose(X, X0 + d * np.cos(psi), atol=1e-9)
    np.testing.assert_allclose(Y, Y0 + d * np.sin(psi), atol=1e-9)
    np.testing.assert_array_equal(route.curvature(L + d[1:]), 0.0)
    np.testing.assert_array_equal(route.heading(L + d), psi)
    Xb, Yb = route.position(np.array([-5.0, -1.0]))
    np.testing.assert_array_equal(Xb, [-5.0, -1.0])
    np.testing.assert_array_equal(Yb, 0.0)
    idx = route.section_index(np.array([-1.0, 0.0, 199.999, 200.0, L, L + 1]))
    np.testing.assert_array_equal(idx, [-1, 0, 0, 1, 4, 5])


# ---------------------------------------------------------------- rates
def test_local_frame_rates_match_finite_differences():
    # d/dt of (dpsi, dy) at speed v = v d/ds_ref; central differences with
    # h = 1e-3 m have truncation error ~h^2 |f'''| ~ 1e-12; tolerance 1e-6 relative
    # (brief).  On the transition, where the frames really move.
    route = get_route("default")
    v, h = 37.0, 1e-3
    x = np.array([-10.25, -8.75, -7.5, 7.5, 8.75, 10.25])
    for s_ref in [route.starts[1] + 20.0, route.starts[1] + 60.0, route.starts[3] + 30.0]:
        rp, ry = local_frame_rates(route, s_ref, x, v)
        p1, y1 = local_frame_offsets(route, s_ref + h, x)
        p0, y0 = local_frame_offsets(route, s_ref - h, x)
        np.testing.assert_allclose(rp, v * (p1 - p0) / (2 * h), rtol=1e-6)
        np.testing.assert_allclose(ry, v * (y1 - y0) / (2 * h), rtol=1e-6)
        assert np.all(np.abs(rp) > 1e-4)  # the check is not vacuous


# ---------------------------------------------------------------- validation
def test_section_reports_all_problems_at_once():
    with pytest.raises(RouteError) as exc:
        Curve(-1.0, -5.0, direction=2, cant=150.0)
    msg = str(exc.value)
    assert len(exc.value.problems) == 4
    for part in ["length must be > 0", "radius must be > 0 [m], got -5.0", "direction",
                 "cant is an angle [rad]"]:
        assert part in msg
    with pytest.raises(RouteError, match="y_L must be <="):
        CubicParabolaTransition(100.0, y_L=20.0)
    with pytest.raises(RouteError, match="inconsistent"):
        CubicParabolaTransition(100.0, end_radius=250.0, y_L=5.7)
    with pytest.raises(RouteError, match="end_radius must be >="):
        CubicParabolaTransition(100.0, end_radius=100.0)
    assert isinstance(RouteError("x"), ValueError)


def test_route_level_joint_problems_named():
    with pytest.raises(RouteError) as exc:
        Route([Straight(100.0), ClothoidTransition(50.0, 300.0), Curve(100.0, 400.0),
               Curve(50.0, 300.0), ClothoidTransition(50.0, 300.0, direction=-1, exit=True)])
    msg = str(exc.value)
    assert "section 1 (clothoid)" in msg and "section 2 (curve) radius 400.0" in msg
    assert "section 4 (clothoid): direction -1 differs" in msg
    with pytest.raises(RouteError, match="followed by a curve, got the route's end"):
        Route([Straight(10.0), ClothoidTransition(50.0, 300.0)])
    # 0.1 % mismatch (thesis rounding 305.3 -> 305 m) is accepted
    Route([Straight(10.0), CubicParabolaTransition(100.0, 305.0, y_L=5.7), Curve(10.0, 305.0)])


def test_route_from_dict_reports_every_problem():
    d = {"sections": [
        {"type": "straight", "length": -3},
        {"type": "curve", "length": 100, "radius": -5, "bogus": 1},
        {"type": "curve", "length": 100, "radius": -5},
        {"type": "spiral", "length": 10},
        {"type": "clothoid", "length": 10},
    ], "extra": 1}
    with pytest.raises(RouteError) as exc:
        route_from_dict(d)
    msg = str(exc.value)
    for part in ["route: unknown keys ['extra']",
                 "section 0 (straight): length must be > 0",
                 "section 1 (curve): unknown keys ['bogus']",
                 "section 2 (curve): radius must be > 0 [m], got -5",
                 "section 3 (spiral): unknown type",
                 "section 4 (clothoid): missing keys ['end_radius']"]:
        assert part in msg, part
    assert len(exc.value.problems) == 6


def test_route_dict_round_trip_is_exact_and_json_able():
    for name in ROUTES:
        route = get_route(name)
        d = json.loads(json.dumps(route_to_dict(route)))
        again = route_from_dict(d)
        assert again.sections == route.sections
        s = np.linspace(-10, route.length + 10, 101)
        np.testing.assert_array_equal(again.heading(s), route.heading(s))


def test_named_routes():
    # "default": the curve radius is the transition's end radius (Eq. 2-9).
    d = get_route("default")
    assert [s.kind for s in d.sections] == ["straight", "cubic_parabola", "curve",
                                            "cubic_parabola", "straight"]
    assert d.sections[2].radius == d.sections[1].end_radius_actual
    assert d.sections[2].length == 400.0 and d.sections[2].cant == 0.1
    t = get_route("thesis-transition")
    assert t.sections[2].radius == pytest.approx(305.316, abs=1e-3)
    assert t.cant(t.length - 1) == 0.0
    with pytest.raises(RouteError, match="unknown route 'nope'"):
        get_route("nope")


def test_linearised_offsets_are_the_linear_model_geometry():
    # shared/thesis/README.md: on a uniform curve the local frames are displaced by x/R and x^2/(2R); the
    # linearised offsets must give exactly that (quadrature of a linear heading: exact to rounding, 1e-12).
    from track_fmu.geometry import Curve, Route, Straight, linearised_frame_offsets

    R = 200.0
    route = Route([Straight(50.0), Curve(400.0, R)])
    x = np.array([10.0, 7.5, 0.0, -7.5, -10.0])
    dpsi, dy = linearised_frame_offsets(route, 250.0, x)
    assert np.allclose(dpsi, x / R, rtol=0, atol=1e-12)
    assert np.allclose(dy, x ** 2 / (2 * R), rtol=0, atol=1e-12)
    # across the straight/curve joint: the body 10 m ahead of a carbody 5 m before the joint is 5 m into the curve
    dpsi, dy = linearised_frame_offsets(route, 45.0, np.array([10.0]))
    assert dpsi[0] == pytest.approx(5.0 / R, rel=1e-12)
    assert dy[0] == pytest.approx(5.0 ** 2 / (2 * R), rel=1e-6)


def test_frame_table_interpolates_the_heading_and_integrates_it():
    # Issue 7: FrameTable on scipy's CubicHermiteSpline. A cubic Hermite interpolant takes the tabulated heading
    # and curvature at the nodes (to rounding, 1e-15 rad and 1e-15 1/m), and across the straight/curve joint of a
    # route with a curvature jump its integral is exact where the heading is linear: over the uniform curve the
    # offsets of a body 10 m ahead are x/R and x^2/2R (Li, thesis, Sec. 2.1) to 1e-12 relative.
    from track_fmu.geometry import Curve, FrameTable, Route, Straight

    R = 200.0
    route = Route([Straight(50.0), Curve(400.0, R)])
    table = FrameTable(route, 0.0, 450.0, 0.05)
    nodes = table.s[::97]
    assert np.abs(table.heading(nodes) - route.heading(nodes)).max() <= 1e-15
    assert np.abs(table.curvature(nodes[nodes > 50.1]) - 1.0 / R).max() <= 1e-15
    dpsi, dy = table.offsets(300.0, np.array([10.0, -10.0]))
    assert dpsi == pytest.approx([10.0 / R, -10.0 / R], rel=1e-12)
    assert dy == pytest.approx([100.0 / (2 * R), 100.0 / (2 * R)], rel=1e-12)
