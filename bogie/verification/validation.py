"""The project's numbers next to the thesis's published ones (the README's validation table).

This module is the one home of the thesis's published numbers that the project is checked against
(:data:`THESIS_KE`, :data:`THESIS_LINKAGE_YAW`, :data:`THESIS_MINIMUM_CONICITIES`,
:data:`THESIS_ATTACK_ANGLE`, :data:`THESIS_TABLE_3_8`, :data:`THESIS_RIDE_RMS`, and for the locked forms
:data:`THESIS_TABLE_7_5`, :data:`THESIS_TABLE_7_6`); the tests read them
from here. Each is kept as printed (a string), because the printed digits set the tolerance: a row
agrees when ``|ours - thesis|`` is at most half a unit of the last printed digit (:func:`half_unit`),
the precision the printed number itself has.

``python -m bogie.verification.validation`` prints the table in Markdown (``--locked-forms``: the
locked-forms subsection, issue 11); ``tests/test_validation.py`` and ``tests/test_locked_forms.py`` check
that the README holds both as generated, so they cannot rot.
"""
from __future__ import annotations

import sys
from dataclasses import dataclass
from decimal import Decimal

import numpy as np

from bogie.analysis.curving import steady_curving, unconstrained_attack_angle
from bogie.analysis.ride import ride_response
from bogie.analysis.stability import critical_speed, critical_speed_map, minimum_conicities
from bogie.units import KMH, MG, to_kmh
from vehicle_fmu.assembly import LOCKED_FORMS, build_vehicle, locked_yaw_stiffnesses
from vehicle_fmu.parameters import effective_stiffnesses, vehicle_parameters
from vehicle_fmu.topology import DOF_INDEX

#: Li, thesis, Sec. 7.3: effective linkage stiffness ke1 of Set 2 [N/m].
THESIS_KE = {"model-1-set-2": "3.37553e7", "model-2-set-2": "0.94563e7"}
#: Li, thesis, Sec. 5.3.3 (via shared/thesis/README.md): linkage yaw stiffness on the wheelset, the bogie
#: frame and the carbody [MN*m].
THESIS_LINKAGE_YAW = {"model-1-set-2": ("30.15", "61.52", "2.46"), "model-2-set-2": ("32.57", "113.75", "0.69")}
#: Li, thesis, Sec. 4.4.2: minimum conicities (xi, zeta_bar) [-] (Eq. 4-15b/4-20b Model I, 4-24b/4-27 Model II).
THESIS_MINIMUM_CONICITIES = {"model-1-set-1": ("0.0167", "0.0073"), "model-1-set-2": ("0.092", "0.043"),
                             "model-2-set-1": ("0.0053", "0.0045"), "model-2-set-2": ("0.0288", "0.022")}
#: Li, thesis, Sec. 3.4: attack angle of an unconstrained wheelset [rad] at cant deficiency phi_d [rad], g = 10 m/s^2.
THESIS_ATTACK_ANGLE = {-0.11: "-6.875e-5", 0.053: "3.313e-5"}
#: Li, thesis, Table 3.8 (R = 200 m, conicity 0.3): elastic yaw moments caused by lever errors [kN*m]:
#: (preset, lever errors, label, (M_psi_w1, M_psi_w2, M_psi_w3, M_psi_w4), M_psi_TL); None where not transcribed.
THESIS_TABLE_3_8 = (
    ("model-1-set-2", {"e_l1": -0.1, "e_l3": -0.1}, "Model I, l1 = 0.945, l3 = 0.81",
     ("19.2213", "-16.4374", "16.4374", "-19.2213"), "-8.4033"),
    ("model-1-set-2", {"e_l1": 0.1, "e_l3": 0.1}, "Model I, l1 = 1.155, l3 = 0.99",
     ("-10.9576", None, None, None), "-1.2743"),
    ("model-2-set-2", {"e_l1": 0.1}, "Model II, l1 = 0.99", ("-4.7843", "4.7843", "-4.7843", "4.7843"), "-1.0362"),
    ("model-2-set-2", {"e_l1": -0.1}, "Model II, l1 = 0.81", ("4.2398", "-4.2398", "4.2398", "-4.2398"), "1.3249"),
)
#: Li, thesis, Sec. 5.3.1: Model I (c_spsi = 1e6 N*m*s/rad, Sec. 5.3) weighted rms at A..E [mg], 200 km/h,
#: conicity 0.1.
THESIS_RIDE_RMS = {"A": "8.85", "B": "7.58", "C": "5.97", "D": "9.02", "E": "10.47"}

# Notes on rows that do not agree (README, "What does not agree")
_NOTES = {
    "zeta_bar, model-2-set-1": "Eq. (4-27) as printed; see README",
    "zeta_bar, model-2-set-2": "Eq. (4-27) as printed; see README",
    "F_E M_psi_w1, Model I, l1 = 1.155, l3 = 0.99": "w2, w3 agree (15.7828); the -10 % case agrees in full",
    "F_E M_psi_TL, Model II, l1 = 0.99": "wheelset moments agree",
    "F_E M_psi_TL, Model II, l1 = 0.81": "same magnitude, opposite sign",
    "unconstrained wheelset attack angle, phi_d = -0.11": "g = 10 m/s^2",
    "unconstrained wheelset attack angle, phi_d = 0.053": "g = 10 m/s^2; ours 3.3125e-5 is exactly half-way",
}


def half_unit(printed: str) -> float:
    """Half a unit of the last printed digit of a number as printed: ``"30.15"`` -> 0.005, ``"3.37553e7"`` -> 50."""
    return 0.5 * 10.0 ** Decimal(printed).as_tuple().exponent


@dataclass(frozen=True)
class Row:
    """One comparison: ``agrees`` is True when |ours - thesis| <= tolerance (half a unit of the printed digit)."""

    quantity: str
    source: str
    printed: str
    ours: float
    unit: str
    note: str = ""

    @property
    def thesis(self) -> float:
        return float(self.printed)

    @property
    def tolerance(self) -> float:
        return half_unit(self.printed)

    @property
    def agrees(self) -> bool:
        # a relative 1e-9 of slack for the binary representation: a value exactly half-way (3.3125e-5
        # against the printed 3.313e-5) rounds to the printed digit and so agrees
        return abs(self.ours - self.thesis) <= self.tolerance * (1 + 1e-9)


def _row(quantity, source, printed, ours, unit):
    return Row(quantity, source, printed, float(ours), unit, _NOTES.get(quantity, ""))


def validation_rows() -> list:
    """Compute every comparison (a few seconds)."""
    rows = []
    I = DOF_INDEX
    for preset, label in (("model-1-set-2", "ke, Model I Set 2"), ("model-2-set-2", "ke1, Model II Set 2")):
        rows.append(_row(label, "Sec. 7.3", THESIS_KE[preset], effective_stiffnesses(vehicle_parameters(preset))["ke1"],
                         "N/m"))
    for preset, name in (("model-1-set-2", "Model I"), ("model-2-set-2", "Model II")):
        E = build_vehicle(vehicle_parameters(preset)).group_elastic_matrix("linkage") / 1e6
        for body, idx, printed in zip(("wheelset", "bogie frame", "carbody"), ("psi_w1", "psi_TL", "psi_b"),
                                      THESIS_LINKAGE_YAW[preset]):
            rows.append(_row(f"linkage yaw stiffness on the {body}, {name}", "Sec. 5.3.3", printed,
                             E[I[idx], I[idx]], "MN*m"))
    for preset, (xi, zeta) in THESIS_MINIMUM_CONICITIES.items():
        mc = minimum_conicities(vehicle_parameters(preset))
        rows.append(_row(f"xi, {preset}", "Sec. 4.4.2, " + mc["xi_equation"], xi, mc["xi"], "-"))
        rows.append(_row(f"zeta_bar, {preset}", "Sec. 4.4.2, " + mc["zeta_bar_equation"].split(" (suspect")[0], zeta,
                         mc["zeta_bar"], "-"))
    g10 = vehicle_parameters("model-1-set-2", {"g": 10.0})
    for phi_d, printed in THESIS_ATTACK_ANGLE.items():
        rows.append(_row(f"unconstrained wheelset attack angle, phi_d = {phi_d:g}", "Sec. 3.4", printed,
                         unconstrained_attack_angle(g10, phi_d), "rad"))
    for preset, errors, label, wheelsets, tl in THESIS_TABLE_3_8:
        res = steady_curving(build_vehicle(vehicle_parameters(preset, errors)), 200.0, 0.3)
        rows.append(_row(f"F_E M_psi_w1, {label}", "Table 3.8", wheelsets[0], res.F_E[I["psi_w1"]] / 1e3, "kN*m"))
        rows.append(_row(f"F_E M_psi_TL, {label}", "Table 3.8", tl, res.F_E[I["psi_TL"]] / 1e3, "kN*m"))
    ride = ride_response(build_vehicle(vehicle_parameters("model-1-set-2", {"c_spsi": 1e6})), 200.0 * KMH, 0.1)
    for point, printed in THESIS_RIDE_RMS.items():
        rows.append(Row(f"Model I weighted rms at {point}, 200 km/h, lambda = 0.1", "Sec. 5.3.1", printed,
                        ride.weighted_rms[point] / MG, "mg", "open question, see README"))
    return rows


# ----------------------------------------------------------------------------------------------------------
# The locked (conventional) forms of Models I and II: the thesis's numbers, and both readings (issue 11)

#: Li, thesis, Table 7.5 (Model I, ke = 3.37553e7 N/m): alpha -> k_ppsi [N*m/rad], printed as k_ppsi x 10 MN*m
#: with three decimals (4.245 -> "4.245e7": one unit of the printed digit is 1e4 N*m).
THESIS_TABLE_7_5 = {20: "4.245e7", 30: "4.860e7", 40: "5.475e7", 50: "6.090e7", 60: "6.705e7", 70: "7.321e7",
                    80: "7.935e7"}
#: Li, thesis, Table 7.6 (Model II, ke1 = ke2 = 0.94563e7 N/m): alpha -> (k_ppsi [N*m/rad], ke3 [N/m]); k_ppsi
#: printed as in Table 7.5, ke3 x 1e9 with three decimals (0.851 -> "0.851e9": one unit is 1e6 N/m).
THESIS_TABLE_7_6 = {90: ("3.947e7", "0.851e9"), 100: ("4.291e7", "0.946e9"), 110: ("4.636e7", "1.040e9"),
                    120: ("4.981e7", "1.135e9"), 130: ("5.325e7", "1.229e9"), 140: ("5.670e7", "1.324e9"),
                    150: ("6.015e7", "1.419e9"), 200: ("7.738e7", "1.891e9")}
# Entries our closed forms (Eq. 7-2b, 7-3b with the Set 2 springs) miss by more than half a printed unit, and why.
TABLE_7_5_6_NOTES = {
    ("Model I", "k_ppsi", 60): "0.57 of a unit: 6.7056 printed 6.705",
    ("Model I", "k_ppsi", 80): "0.95 of a unit: 7.9359 printed 7.935; no one ke fits alpha = 70 and 80 both",
    ("Model II", "ke3", 150): "0.56 of a unit: ke3 = 150 ke1 = 1.41844e9 printed 1.419",
}
# The locked forms of Tables 7.7 / 7.8 (Li, thesis, Sec. 7.4): Model I at alpha = 30, Model II at alpha = 140.
LOCKED_FORM_CASES = (("Model I", "model-1-set-2", 30.0), ("Model II", "model-2-set-2", 140.0))
LOCKED_FORM_CONICITIES = (0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4)
# Sec. 7.4 on Fig. 7.15: "alpha does not affect the stability of Model I if the relation in Eq. (7-2b) is used".
FIG_7_15_ALPHAS = (20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0)
FIG_7_15_CONICITIES = (0.1, 0.2, 0.3)


def locked_form_table_rows() -> list:
    """Tables 7.5 / 7.6 against ours: k_ppsi (and ke3, Model II) over alpha with ke held (Eq. 7-2b, 7-3b).

    k_ppsi = b^2 k_w is the same in both readings of the locked form (it is the wheelset rods');
    ours are read off the thesis reading's elastic matrix (``locked_yaw_stiffnesses``). Tolerance:
    half a unit of the printed digit (:class:`Row`).
    """
    rows = []
    cases = [("Model I", "model-1-set-2", "Table 7.5", a, {"k_ppsi": k}) for a, k in THESIS_TABLE_7_5.items()]
    cases += [("Model II", "model-2-set-2", "Table 7.6", a, {"k_ppsi": k, "ke3": e})
              for a, (k, e) in THESIS_TABLE_7_6.items()]
    for model, preset, table, alpha, thesis in cases:
        p = vehicle_parameters(preset, alpha=float(alpha))
        ours = {"k_ppsi": locked_yaw_stiffnesses(p, "thesis")["k_ppsi_outboard"],
                "ke3": effective_stiffnesses(p).get("ke3")}
        for name, printed in thesis.items():
            rows.append(Row(f"{name}, {model}, alpha = {alpha:g}", f"{table}, Eq. (7-{'2' if model == 'Model I' else '3'}b)",
                            printed, float(ours[name]), "N*m/rad" if name == "k_ppsi" else "N/m",
                            TABLE_7_5_6_NOTES.get((model, name, alpha), "")))
    return rows


def locked_form_critical_speeds(conicities=LOCKED_FORM_CONICITIES) -> dict:
    """Critical speeds [m/s] of both readings of the locked forms of Tables 7.7 / 7.8 against conicity.

    Returns
    -------
    dict
        ``{model: {"levers": [...], "thesis": [...]}}`` for Model I (alpha = 30) and Model II
        (alpha = 140), Set 2, no secondary yaw damping; None where stable to 150 m/s (540 km/h).
    """
    out = {}
    for model, preset, alpha in LOCKED_FORM_CASES:
        p = vehicle_parameters(preset, alpha=alpha)
        out[model] = {form: [critical_speed(build_vehicle(p, "locked", form), lam, classify=False).critical_speed
                             for lam in conicities] for form in LOCKED_FORMS}
    return out


def fig_7_15_alpha_sensitivity(alphas=FIG_7_15_ALPHAS, conicities=FIG_7_15_CONICITIES) -> dict:
    """Model I locked critical speed [m/s] over alpha with ke held (Eq. 7-2b), both readings.

    Returns
    -------
    dict
        ``{form: array (len(conicities), len(alphas))}`` [m/s], NaN where stable to 150 m/s.
    """
    return {form: critical_speed_map(vehicle_parameters("model-1-set-2"), "alpha", alphas, "conicity", conicities,
                                     joint_b="locked", locked_form=form).critical_speed for form in LOCKED_FORMS}


def locked_forms_markdown() -> str:
    """The README's locked-forms tables (Tables 7.5 / 7.6, both readings' stiffnesses and critical speeds [km/h])."""
    lines = [markdown_table(locked_form_table_rows()), "",
             "| form (Set 2) | alpha | k_ppsi a wheelset [MN*m] | k_spsi a bogie, levers [MN*m] | "
             "k_spsi a bogie, thesis [MN*m] |", "|---|---|---|---|---|"]
    for model, preset, alpha in LOCKED_FORM_CASES:
        p = vehicle_parameters(preset, alpha=alpha)
        lv, th = locked_yaw_stiffnesses(p, "levers"), locked_yaw_stiffnesses(p, "thesis")
        lines.append(f"| {model} | {alpha:g} | {th['k_ppsi_outboard'] / 1e6:.4g} | {lv['k_spsi'] / 1e6:.4g} "
                     f"(= k_ppsi/{lv['alpha']:.4g}) | {th['k_spsi'] / 1e6:.4g} (= k_ppsi/{th['alpha']:.4g}) |")
    speeds = locked_form_critical_speeds()

    def kmh(v):  # [m/s] -> the report's km/h
        return "stable" if v is None else f"{to_kmh(v):.1f}"

    def ratio(a, b):
        return "" if a is None or b is None else f"{a / b:.3f}"

    lines += ["", "| conicity | Model I levers | Model I thesis | levers/thesis | Model II levers | Model II thesis "
              "| levers/thesis |", "|---|---|---|---|---|---|---|"]
    m1, m2 = speeds["Model I"], speeds["Model II"]
    for i, lam in enumerate(LOCKED_FORM_CONICITIES):
        lines.append(f"| {lam:g} | {kmh(m1['levers'][i])} | {kmh(m1['thesis'][i])} | "
                     f"{ratio(m1['levers'][i], m1['thesis'][i])} | {kmh(m2['levers'][i])} | "
                     f"{kmh(m2['thesis'][i])} | {ratio(m2['levers'][i], m2['thesis'][i])} |")
    sens = fig_7_15_alpha_sensitivity()
    lines += ["", "| Model I, ke held [km/h] | " + " | ".join(f"alpha = {a:g}" for a in FIG_7_15_ALPHAS)
              + " | spread |", "|---|" + "---|" * (len(FIG_7_15_ALPHAS) + 1)]
    for form, grid in sens.items():
        for lam, row in zip(FIG_7_15_CONICITIES, grid):
            spread = (np.nanmax(row) - np.nanmin(row)) / np.nanmin(row)
            lines.append(f"| {form}, conicity {lam:g} | " + " | ".join(kmh(None if np.isnan(v) else v) for v in row)
                         + f" | {100 * spread:.1f} % |")
    return "\n".join(lines)


def markdown_table(rows=None) -> str:
    rows = validation_rows() if rows is None else rows
    lines = ["| quantity | thesis | ours | tolerance | unit | source | agrees | note |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        note = r.note
        rel = abs(r.ours / r.thesis - 1.0)
        if not r.agrees and rel < 1e-3:  # a near miss: say by how much
            note = "; ".join(filter(None, (note, f"off by {abs(r.ours - r.thesis):.2g} ({100 * rel:.2g} %)")))
        lines.append(f"| {r.quantity} | {r.printed} | {r.ours:.6g} | {r.tolerance:g} | {r.unit} | {r.source} | "
                     f"{'yes' if r.agrees else '**no**'} | {note} |")
    return "\n".join(lines)


if __name__ == "__main__":  # pragma: no cover
    print(locked_forms_markdown() if "--locked-forms" in sys.argv[1:] else markdown_table())
