"""Fast physics tests of the vehicle model (no FMI tools).

Each test cites the thesis result or analytic solution it checks, with the
tolerance and why.
"""
import math

import numpy as np
import pytest

from bogie.analysis.curving import (
    necessary_conicity,
    perfect_steering_report,
    steady_curving,
    unconstrained_attack_angle,
)
from bogie.analysis.stability import critical_speed, minimum_conicities
from bogie.units import KMH, MRAD
from bogie.verification.oracles import critical_speed_fixed_scan
from bogie.verification.validation import (
    THESIS_KE,
    THESIS_LINKAGE_YAW,
    THESIS_MINIMUM_CONICITIES,
    THESIS_TABLE_3_8,
    half_unit,
)
from bogie_core.errors import ModelError, ParameterError, UnknownNameError
from vehicle_fmu.assembly import (
    LinearRailSystem,
    build_vehicle,
    creep_damping_per_speed,
    creep_stiffness,
    nullity,
)
from vehicle_fmu.parameters import (
    PRESETS,
    apply_alpha,
    effective_stiffnesses,
    parse_override,
    parse_overrides,
    vehicle_parameters,
    with_values,
)
from vehicle_fmu.state_space import state_matrix
from vehicle_fmu.topology import DOF_INDEX

I = DOF_INDEX
MN = 1e6


def model(preset, joint_b="free", **overrides):
    return build_vehicle(vehicle_parameters(preset, overrides), joint_b)


# ---------------------------------------------------------------- effective stiffnesses

def test_effective_stiffness_set2():
    # shared/thesis/README.md and Li, thesis, Sec. 7.3: ke = 3.37553e7 (Model I), ke1 = 0.94563e7 (Model II)
    # (THESIS_KE); printed to 6 significant figures -> 1e-5 relative.
    ke_1, ke_2 = float(THESIS_KE["model-1-set-2"]), float(THESIS_KE["model-2-set-2"])
    assert effective_stiffnesses(vehicle_parameters("model-1-set-2"))["ke1"] == pytest.approx(ke_1, rel=1e-5)
    assert effective_stiffnesses(vehicle_parameters("model-1-set-2"))["ke2"] == pytest.approx(ke_1, rel=1e-5)
    assert effective_stiffnesses(vehicle_parameters("model-2-set-2"))["ke1"] == pytest.approx(ke_2, rel=1e-5)


@pytest.mark.parametrize("preset, expected", [
    # Li, thesis, Sec. 5.3.3 via shared/thesis/README.md: linkage yaw stiffness on wheelset / bogie frame /
    # carbody [MN*m] (THESIS_LINKAGE_YAW), printed to 0.01 MN*m -> tolerance 0.006 MN*m (30.1443 and 113.745
    # are a few thousandths past half a unit: see the validation table).
    (preset, tuple(map(float, values))) for preset, values in THESIS_LINKAGE_YAW.items()
])
def test_linkage_yaw_stiffnesses(preset, expected):
    E = model(preset).group_elastic_matrix("linkage")
    got = (E[I["psi_w1"], I["psi_w1"]], E[I["psi_TL"], I["psi_TL"]], E[I["psi_b"], I["psi_b"]])
    assert np.allclose(np.array(got) / MN, expected, atol=0.006)


def test_model1_linkage_matrix_is_eq_3_2b():
    # The condensed lever matrix must equal E_L of Li, thesis, Eq. (3-2b) with g_i = b * lever lengths
    # (Eq. 3-2a); exact algebra -> 1e-9 relative.
    p = vehicle_parameters("model-1-set-2")
    E = model("model-1-set-2").group_elastic_matrix("linkage")
    ke = effective_stiffnesses(p)
    b, l1, l2, l3, l4 = p.b, p.l1, p.l2, p.l3, p.l4
    g1, g2, g3, g4, g5, g6 = b * l1, b * (l1 + l2), b * l2, b * (l3 + l4), b * l3, b * l4
    dofs = [I["psi_w1"], I["psi_w2"], I["psi_TL"]]
    expected = np.array([
        [g1 ** 2 * ke["ke1"], 0.0, -g1 * g2 * ke["ke1"]],
        [0.0, g4 ** 2 * ke["ke2"], -g4 * g5 * ke["ke2"]],
        [-g1 * g2 * ke["ke1"], -g4 * g5 * ke["ke2"], g2 ** 2 * ke["ke1"] + g5 ** 2 * ke["ke2"]],
    ])
    assert np.allclose(E[np.ix_(dofs, dofs)], expected, rtol=1e-9)
    assert E[I["psi_w1"], I["psi_b"]] == pytest.approx(g1 * g3 * ke["ke1"], rel=1e-9)
    assert E[I["psi_w2"], I["psi_b"]] == pytest.approx(-g4 * g6 * ke["ke2"], rel=1e-9)


def test_model2_inter_wheelset_stiffness_eq_3_6b():
    # Li, thesis, Eq. (3-6b): E_L[psi_wo, psi_wi] = g7 g8 ke3 with g7 = b l3, g8 = b l2.
    p = vehicle_parameters("model-2-set-2")
    E = model("model-2-set-2").group_elastic_matrix("linkage")
    ke3 = effective_stiffnesses(p)["ke3"]
    assert E[I["psi_w1"], I["psi_w2"]] == pytest.approx(p.b * p.l3 * p.b * p.l2 * ke3, rel=1e-9)


@pytest.mark.parametrize("preset", ["model-1-set-2", "model-2-set-2"])
def test_locked_form_yaw_stiffnesses(preset):
    # Li, thesis, Sec. 7.2: joint B locked -> k_ppsi = b^2 k_w per wheelset, k_spsi = b^2 k_b per bogie.
    p = vehicle_parameters(preset)
    E = model(preset, "locked").group_elastic_matrix("linkage")
    kb = p.k_bo + p.k_bi if preset.startswith("model-1") else p.k_boi
    assert E[I["psi_w1"], I["psi_w1"]] == pytest.approx(p.b ** 2 * p.k_wo, rel=1e-12)
    assert E[I["psi_w1"], I["psi_TL"]] == pytest.approx(-p.b ** 2 * p.k_wo, rel=1e-12)
    assert E[I["psi_TL"], I["psi_b"]] == pytest.approx(-p.b ** 2 * kb, rel=1e-12)
    assert E[I["psi_w1"], I["psi_b"]] == 0.0  # no wheelset-carbody coupling once the lever is part of the frame


@pytest.mark.parametrize("preset, alpha", [("model-1-set-2", 30.0), ("model-2-set-2", 140.0)])
def test_alpha_of_set2_reproduces_set2(preset, alpha):
    # shared/thesis/README.md: Set 2 has alpha = 30 (Model I) and 140 (Model II); Eq. (7-2b)/(7-3b) with those
    # alphas must return the Set 2 springs (exact algebra, 1e-9).
    p = vehicle_parameters(preset)
    q = apply_alpha(p, alpha)
    assert q.k_wo == pytest.approx(p.k_wo, rel=1e-9)
    assert (q.k_bo if preset.startswith("model-1") else q.k_boi) == pytest.approx(
        p.k_bo if preset.startswith("model-1") else p.k_boi, rel=1e-9)


@pytest.mark.parametrize("alpha, beta_I, beta_II_e1, beta_II_e3", [
    # Li, thesis, Table 7.4: beta = ke / k_ppsi, printed to 2 decimals -> tolerance 0.006.
    (1, 1.10, 1.08, 1.08), (10, 0.93, 0.80, 7.95), (40, 0.62, 0.43, 17.02), (100, 0.37, 0.22, 22.04),
    (150, 0.28, 0.16, 23.58),
])
def test_table_7_4_beta(alpha, beta_I, beta_II_e1, beta_II_e3):
    for preset, expected in (("model-1-set-2", {"ke1": beta_I}), ("model-2-set-2", {"ke1": beta_II_e1, "ke3": beta_II_e3})):
        q = apply_alpha(vehicle_parameters(preset), alpha)
        kppsi = q.b ** 2 * q.k_wo
        ke = effective_stiffnesses(q)
        for name, beta in expected.items():
            assert ke[name] / kppsi == pytest.approx(beta, abs=0.006 * max(1, beta)), (preset, alpha, name)


def test_set_effective_stiffnesses_round_trip():
    # Inverting Eq. (3-1)/(3-4) must give back the requested values (exact algebra).
    q = with_values(vehicle_parameters("model-2-set-2"), {"ke1": 2e7, "ke2": 3e7, "ke3": 5e8})
    ke = effective_stiffnesses(q)
    assert (ke["ke1"], ke["ke2"], ke["ke3"]) == pytest.approx((2e7, 3e7, 5e8), rel=1e-9)
    q = with_values(vehicle_parameters("model-1-set-2"), {"ke1": 1e8})
    assert effective_stiffnesses(q)["ke1"] == pytest.approx(1e8, rel=1e-12)


# ---------------------------------------------------------------- degeneracy

@pytest.mark.parametrize("preset, joint_b, P", [
    # Li, thesis, Eq. (2-25) and Sec. 3.1.1: P = 4 for the perfect-steering vehicles, 2 for conventional ones.
    ("model-1-set-1", "free", 4), ("model-1-set-2", "free", 4), ("model-2-set-1", "free", 4),
    ("model-2-set-2", "free", 4), ("appendix-a", "free", 4), ("conventional", "free", 2),
    ("model-1-set-2", "locked", 2), ("model-2-set-2", "locked", 2),
])
def test_nullity(preset, joint_b, P):
    assert nullity(model(preset, joint_b).E) == P


def test_zero_stiffness_lever_is_refused():
    with pytest.raises(ModelError, match="lever"):
        model("model-1-set-2", k_bo=0.0, k_wo=0.0)


# ---------------------------------------------------------------- bad input

def test_bad_parameters_all_reported():
    with pytest.raises(ParameterError) as exc:
        vehicle_parameters("model-1-set-2", {"m_w": -1.0, "k_py": -5.0})
    assert len(exc.value.problems) == 2 and "m_w" in str(exc.value) and "k_py" in str(exc.value)


def test_unknown_names():
    with pytest.raises(UnknownNameError, match="unknown preset 'model-3'"):
        vehicle_parameters("model-3")
    with pytest.raises(UnknownNameError, match="k_pyy.*did you mean k_py"):
        vehicle_parameters("model-1-set-2", {"k_pyy": 1.0})
    with pytest.raises(ParameterError, match="malformed --set"):
        parse_override("k_py")
    with pytest.raises(ParameterError, match="is not a number"):
        parse_override("k_py=abc")


def test_every_preset_value_has_a_source():
    for p in PRESETS.values():
        assert set(p.values) <= set(p.sources), p.name


# ---------------------------------------------------------------- creep: closed forms

def _wheelset_on_springs(ky, kpsi, params):
    N0 = creep_stiffness(params, 0.0)[:2, :2]
    N1 = creep_stiffness(params, 1.0)[:2, :2] - N0
    return LinearRailSystem(M=np.diag([params.m_w, params.I_wz]), C=np.zeros((2, 2)), E=np.diag([ky, kpsi]),
                            G0=creep_damping_per_speed(params)[:2, :2], N0=N0, N1=N1)


@pytest.mark.parametrize("lam", [0.05, 0.1, 0.3])
def test_closed_form_critical_speed_of_wheelset_on_springs(lam):
    # shared/thesis/README.md: V_c^2 = 4 a0 r0 (I f22 + m f11 a0^2)(f11 a0^2 k_y + f22 k_psi) /
    # [4 lambda (I f22 + m f11 a0^2)^2 - a0 r0 (I k_y - m k_psi)^2]. Bisection to 0.001 km/h -> tolerance 0.002 km/h.
    p = vehicle_parameters("conventional")
    ky, kpsi = 5e6, 10e6
    sys_ = _wheelset_on_springs(ky, kpsi, p)
    res = critical_speed(sys_, lam, vmax=3000 * KMH, tolerance=0.001 * KMH, classify=False)
    got = res.critical_speed / KMH
    a0, r0, Iw, m, f11, f22 = p.a0, p.r0, p.I_wz, p.m_w, p.f11, p.f22
    X = Iw * f22 + m * f11 * a0 ** 2
    vc = math.sqrt(4 * a0 * r0 * X * (f11 * a0 ** 2 * ky + f22 * kpsi) / (4 * lam * X ** 2 - a0 * r0 * (Iw * ky - m * kpsi) ** 2))
    assert got == pytest.approx(vc * 3.6, abs=0.002)


@pytest.mark.parametrize("lam", [0.05, 0.2])
def test_kinematic_frequency_of_free_wheelset(lam):
    # Li, thesis, Sec. 4.2 (Klingel): omega = v sqrt(lambda / (a0 r0)) for an unconstrained wheelset. Inertia
    # shifts it by O((v/V_ref)^2); at 1 m/s the shift is < 1e-4 -> tolerance 1e-3 relative.
    p = vehicle_parameters("conventional")
    v = 1.0
    w = np.linalg.eigvals(state_matrix(_wheelset_on_springs(0.0, 0.0, p), v, lam))
    omega = np.abs(w.imag).max()
    assert omega == pytest.approx(v * math.sqrt(lam / (p.a0 * p.r0)), rel=1e-3)


# ---------------------------------------------------------------- steady curving

@pytest.mark.parametrize("preset", ["model-1-set-1", "model-1-set-2", "model-2-set-1", "model-2-set-2", "appendix-a"])
@pytest.mark.parametrize("radius", [150.0, 200.0, 600.0, -300.0])
@pytest.mark.parametrize("lam", [0.1, 0.3])
def test_perfect_steering_on_uniform_curves(preset, radius, lam):
    # Li, thesis, Sec. 2.5 and 3.2: with F_E = 0 and zero cant deficiency every wheelset is radial (zero attack
    # angle) on its pure rolling line y = -a0 r0 / (lambda R) (Eq. 2-16). Exact in the linear model: the attack
    # angles are rounding (< 1e-12 rad), y to 1e-9 relative.
    m = model(preset)
    res = steady_curving(m, radius, lam, 0.0)
    p = m.params
    assert np.abs(res.attack_angle / MRAD).max() < 1e-9
    assert np.allclose(res.lateral_displacement, -p.a0 * p.r0 / (lam * radius), rtol=1e-9)


@pytest.mark.parametrize("preset, joint_b", [("conventional", "free"), ("model-1-set-2", "locked"),
                                             ("model-2-set-2", "locked"), ("model-1-set-2", "free")])
def test_no_perfect_steering_for_conventional_forms(preset, joint_b):
    # Li, thesis, Sec. 2.5: any bending stiffness (conventional vehicle, locked lever) gives attack angles.
    # Geometric errors (Sec. 3.3) do too: the last case adds a 10 % error to l1.
    extra = {"e_l1": 0.1} if joint_b == "free" else {}
    m = model(preset, joint_b, **extra)
    res = steady_curving(m, 200.0, 0.3)
    assert np.abs(res.attack_angle / MRAD).max() > 0.01
    assert not perfect_steering_report(m)["perfect_steering"]
    assert perfect_steering_report(model("model-2-set-2"))["perfect_steering"]


def test_lateral_force_balance_under_cant_deficiency():
    # Newton: in the steady state the lateral creep forces 2 f22 psi_i of the wheelsets carry the whole vehicle's
    # cant-deficiency force W phi_d (Li, thesis, Eq. 2-13a, 2-14); exact -> 1e-9 relative.
    for preset in ("model-1-set-2", "model-2-set-2", "conventional"):
        for phi_d in (-0.11, 0.053):
            m = model(preset, g=10.0)
            res = steady_curving(m, 200.0, 0.3, phi_d)
            p = m.params
            total_weight = (4 * p.m_w + 2 * p.m_T + p.m_b) * p.g
            assert 2 * p.f22 * np.sum(res.attack_angle) == pytest.approx(total_weight * phi_d, rel=1e-9)


def test_unconstrained_wheelset_cant_deficiency_section_3_4():
    # Li, thesis, Sec. 3.4: psi = -6.875e-5 at phi_d = -0.11 and 3.313e-5 at 0.053, with g = 10 m/s^2
    # (shared/thesis/README.md); printed to 4 significant figures.
    p = vehicle_parameters("model-1-set-2", {"g": 10.0})
    assert unconstrained_attack_angle(p, -0.11) == pytest.approx(-6.875e-5, rel=1e-9)
    assert unconstrained_attack_angle(p, 0.053) == pytest.approx(3.313e-5, rel=2e-4)


def test_cant_deficiency_attack_angles_small_for_perfect_steering():
    # Li, thesis, Sec. 3.4: under cant deficiency the perfect-steering wheelsets' attack angles stay of the order
    # of the vehicle weight share W_total phi_d / (8 f22) while the conventional vehicle's are dominated by the
    # bending stiffness (~5 mrad on R = 200 m). Check: perfect steering within 3x the weight share.
    for preset in ("model-1-set-2", "model-2-set-2"):
        m = model(preset, g=10.0)
        p = m.params
        share = (4 * p.m_w + 2 * p.m_T + p.m_b) * p.g * 0.11 / (8 * p.f22)
        res = steady_curving(m, 200.0, 0.3, -0.11)
        assert np.abs(res.attack_angle).max() < 3 * share
    conv = steady_curving(model("conventional", g=10.0), 200.0, 0.3, -0.11)
    assert np.abs(conv.attack_angle / MRAD).max() > 4.0


@pytest.mark.parametrize("preset, errors, expected_kNm", [
    # Li, thesis, Table 3.8 (R = 200 m): elastic yaw moments M_psi_w1..w4 caused by lever errors [kN*m],
    # printed to 5 significant figures -> 2e-4 relative (THESIS_TABLE_3_8; the +10 % Model I case does not
    # agree, see the validation table).
    (preset, errors, tuple(map(float, wheelsets))) for preset, errors, label, wheelsets, _ in THESIS_TABLE_3_8
    if label != "Model I, l1 = 1.155, l3 = 0.99"
])
def test_table_3_8_elastic_forces(preset, errors, expected_kNm):
    res = steady_curving(model(preset, **errors), 200.0, 0.3)
    got = res.F_E[[I["psi_w1"], I["psi_w2"], I["psi_w3"], I["psi_w4"]]] / 1e3
    assert np.allclose(got, expected_kNm, rtol=2e-4)
    assert abs(res.F_E[I["psi_b"]]) < 1e-6  # Table 3.8: M_psi_b = 0


def test_necessary_conicity_appendix_a():
    # Li, thesis, Appendix A Sec. 2.3: lambda >= 0.324 avoids flange contact for 5 mm clearance on R = 200 m
    # (Eq. 13: a0 r0 / (R y)); Brent to 1e-6 -> tolerance 1e-5.
    assert necessary_conicity(model("appendix-a"), 200.0) == pytest.approx(0.324, abs=1e-5)
    conv = necessary_conicity(model("conventional"), 2000.0)
    assert conv is not None and conv > 0.324 / 10  # stiff conventional wheelsets need more than the pure-rolling value


# ---------------------------------------------------------------- stability

@pytest.mark.parametrize("preset, xi, zeta, tol", [
    # Li, thesis, Sec. 4.4.2 (THESIS_MINIMUM_CONICITIES): Model I Set 1 / 2 xi = 0.0167 / 0.092, zeta_bar =
    # 0.0073 / 0.043 (Eq. 4-15, 4-20); Model II xi = 0.0053 / 0.0288 (Eq. 4-24b; its zeta_bar of Eq. 4-27 does
    # not agree). Tolerance: one unit of the last printed digit (we get zeta_bar = 0.00725 for Set 1, which
    # the thesis printed as 0.0073).
    (preset, float(xi), float(zeta) if preset.startswith("model-1") else None, 2 * half_unit(xi))
    for preset, (xi, zeta) in THESIS_MINIMUM_CONICITIES.items()
])
def test_minimum_conicities(preset, xi, zeta, tol):
    got = minimum_conicities(vehicle_parameters(preset))
    assert got["xi"] == pytest.approx(xi, abs=tol)
    if zeta is not None:
        assert got["zeta_bar"] == pytest.approx(zeta, abs=tol)


def test_instability_classes_model_1_set_2():
    # Li, thesis, Sec. 4.3 and Fig. 4.4: Model I Set 2 is unstable from rest at very low conicity (low-speed
    # instability, lambda < ~0.035), unstable in one bogie only at low conicity (dynamic instability in low
    # conicity) and in both bogies at high conicity (conventional instability).
    m = model("model-1-set-2")
    low = critical_speed(m, 0.01)
    assert low.critical_speed == 0.0 and low.instability == "low-speed"
    one = critical_speed(m, 0.05)
    assert one.instability == "dynamic-low-conicity" and one.mode.bogie in ("leading", "trailing")
    both = critical_speed(m, 0.3)
    assert both.instability == "conventional"
    assert one.critical_speed < critical_speed(m, 0.075).critical_speed  # rises with conicity in O2
    assert both.critical_speed < critical_speed(m, 0.2).critical_speed  # falls with conicity in O1


def test_conventional_vehicle_both_bogies_and_stable_to_high_speed():
    # Li, thesis, Sec. 4.2: the symmetric conventional vehicle's bogies go unstable together.
    r = critical_speed(model("conventional"), 0.2)
    assert r.instability == "conventional" and r.mode.bogie == "both" and r.mode.nature == "oscillatory"


def test_critical_speed_bracketing_matches_fine_scan():
    # The bracketing + bisection result must lie within one step of the naive 1 km/h scan (its resolution).
    m = model("model-2-set-2")
    fast = critical_speed(m, 0.2, classify=False).critical_speed / KMH
    naive = critical_speed_fixed_scan(m, 0.2, step=1.0 * KMH) / KMH
    assert naive - 1.0 <= fast <= naive


def test_stability_bad_input():
    with pytest.raises(ParameterError, match="conicity must be > 0"):
        critical_speed(model("model-1-set-2"), 0.0)

    with pytest.raises(ParameterError, match="speed must be > 0"):
        state_matrix(model("model-1-set-2"), -1.0, 0.1)


def test_overrides_string_parsed_once_with_derived_parameters():
    # issue 7: the vehicle FMU's overrides string (NAME=VALUE;...) is parsed by one function, which takes the
    # derived parameters too; with_values applies them (Eq. 3-1: ke1 = ke2 = ke for Model I Set 2)
    assert parse_overrides("k_py=5e6; ;ke=4e7") == {"k_py": 5e6, "ke": 4e7}
    p = vehicle_parameters("model-1-set-2", parse_overrides("ke=4e7"))
    assert effective_stiffnesses(p)["ke1"] == pytest.approx(4e7, rel=1e-12)
    assert effective_stiffnesses(p)["ke2"] == pytest.approx(4e7, rel=1e-12)
    with pytest.raises(ParameterError, match="ke sets ke1 = ke2"):
        vehicle_parameters("model-1-set-2", {"ke": 4e7, "ke1": 3e7})
