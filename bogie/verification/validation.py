"""The project's numbers next to the thesis's published ones (the README's validation table).

``python -m bogie.verification.validation`` prints the table in Markdown; ``tests/test_validation.py``
runs it so the table cannot rot.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vehicle_fmu.assembly import build_vehicle
from vehicle_fmu.parameters import effective_stiffnesses, vehicle_parameters
from vehicle_fmu.topology import DOF_INDEX


@dataclass(frozen=True)
class Row:
    """One comparison: ``agrees`` is True when |ours - thesis| <= tolerance."""

    quantity: str
    source: str
    thesis: float
    ours: float
    tolerance: float
    unit: str
    note: str = ""

    @property
    def agrees(self) -> bool:
        return abs(self.ours - self.thesis) <= self.tolerance


def validation_rows() -> list:
    """Compute every comparison (a few seconds)."""
    from bogie.analysis.curving import steady_curving, unconstrained_attack_angle
    from bogie.analysis.ride import ride_response
    from bogie.analysis.stability import minimum_conicities

    rows = []
    m1, m2 = vehicle_parameters("model-1-set-2"), vehicle_parameters("model-2-set-2")
    rows.append(Row("ke, Model I Set 2", "Sec. 7.3", 3.37553e7, effective_stiffnesses(m1)["ke1"], 5e1, "N/m"))
    rows.append(Row("ke1, Model II Set 2", "Sec. 7.3", 0.94563e7, effective_stiffnesses(m2)["ke1"], 5e1, "N/m"))
    I = DOF_INDEX
    for name, p, expect in (("Model I", m1, (30.15, 61.52, 2.46)), ("Model II", m2, (32.57, 113.75, 0.69))):
        E = build_vehicle(p).group_elastic_matrix("linkage") / 1e6
        for body, idx, val in zip(("wheelset", "bogie frame", "carbody"), ("psi_w1", "psi_TL", "psi_b"), expect):
            rows.append(Row(f"linkage yaw stiffness on the {body}, {name}", "Sec. 5.3.3", val, E[I[idx], I[idx]],
                            0.006, "MN*m"))
    for preset, xi, zeta in (("model-1-set-1", 0.0167, 0.0073), ("model-1-set-2", 0.092, 0.043),
                             ("model-2-set-1", 0.0053, 0.0045), ("model-2-set-2", 0.0288, 0.022)):
        mc = minimum_conicities(vehicle_parameters(preset))
        tol = 10 ** -(len(str(xi).split(".")[1]))
        rows.append(Row(f"xi, {preset}", "Sec. 4.4.2, " + mc["xi_equation"], xi, mc["xi"], tol, "-"))
        ztol = 10 ** -(len(str(zeta).split(".")[1]))
        note = "Eq. (4-27) as printed; see README" if "4-27" in mc["zeta_bar_equation"] else ""
        rows.append(Row(f"zeta_bar, {preset}", "Sec. 4.4.2, " + mc["zeta_bar_equation"].split(" (suspect")[0], zeta,
                        mc["zeta_bar"], ztol, "-", note))
    g10 = vehicle_parameters("model-1-set-2", {"g": 10.0})
    rows.append(Row("unconstrained wheelset attack angle, phi_d = -0.11", "Sec. 3.4", -6.875e-5,
                    unconstrained_attack_angle(g10, -0.11), 5e-9, "rad", "g = 10 m/s^2"))
    rows.append(Row("unconstrained wheelset attack angle, phi_d = 0.053", "Sec. 3.4", 3.313e-5,
                    unconstrained_attack_angle(g10, 0.053), 1e-8, "rad", "g = 10 m/s^2; 3.3125e-5 printed to 4 digits"))
    for preset, errors, label, thesis, notes in (
            ("model-1-set-2", {"e_l1": -0.1, "e_l3": -0.1}, "Model I, l1 = 0.945, l3 = 0.81", (19.2213, -8.4033),
             ("", "")),
            ("model-1-set-2", {"e_l1": 0.1, "e_l3": 0.1}, "Model I, l1 = 1.155, l3 = 0.99", (-10.9576, -1.2743),
             ("w2, w3 agree (15.7828); the -10 % case agrees in full", "")),
            ("model-2-set-2", {"e_l1": 0.1}, "Model II, l1 = 0.99", (-4.7843, -1.0362), ("", "wheelset moments agree")),
            ("model-2-set-2", {"e_l1": -0.1}, "Model II, l1 = 0.81", (4.2398, 1.3249), ("", "same magnitude, opposite sign"))):
        res = steady_curving(build_vehicle(vehicle_parameters(preset, errors)), 200.0, 0.3)
        rows.append(Row(f"F_E M_psi_w1, {label}", "Table 3.8", thesis[0], res.F_E[I["psi_w1"]] / 1e3, 5e-4, "kN*m",
                        notes[0]))
        rows.append(Row(f"F_E M_psi_TL, {label}", "Table 3.8", thesis[1], res.F_E[I["psi_TL"]] / 1e3, 5e-4, "kN*m",
                        notes[1]))
    ride = ride_response(build_vehicle(vehicle_parameters("model-1-set-2", {"c_spsi": 1e6})), 200.0, 0.1)
    for point, val in zip("ABCDE", (8.85, 7.58, 5.97, 9.02, 10.47)):
        rows.append(Row(f"Model I weighted rms at {point}, 200 km/h, lambda = 0.1", "Sec. 5.3.1", val,
                        ride.weighted_rms_mg[point], 0.005, "mg", "open question, see README"))
    return rows


# ----------------------------------------------------------------------------------------------------------
# The locked (conventional) forms of Models I and II: the thesis's numbers, and both readings (issue 11)

# Li, thesis, Table 7.5 (Model I, ke = 3.37553e7 N/m): alpha -> k_ppsi [N*m/rad], printed as k_ppsi x 10 MN*m
# with three decimals, so one unit of the printed digit is 1e4 N*m.
THESIS_TABLE_7_5 = {20: 42.45e6, 30: 48.60e6, 40: 54.75e6, 50: 60.90e6, 60: 67.05e6, 70: 73.21e6, 80: 79.35e6}
# Li, thesis, Table 7.6 (Model II, ke1 = ke2 = 0.94563e7 N/m): alpha -> (k_ppsi [N*m/rad], ke3 [N/m]); ke3 is
# printed x 1e9 with three decimals (one unit = 1e6 N/m).
THESIS_TABLE_7_6 = {90: (39.47e6, 0.851e9), 100: (42.91e6, 0.946e9), 110: (46.36e6, 1.040e9),
                    120: (49.81e6, 1.135e9), 130: (53.25e6, 1.229e9), 140: (56.70e6, 1.324e9),
                    150: (60.15e6, 1.419e9), 200: (77.38e6, 1.891e9)}
TABLE_7_5_6_UNITS = {"k_ppsi": 1e4, "ke3": 1e6}  # one unit of the printed digit [N*m/rad, N/m]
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
    half a unit of the printed digit.
    """
    from vehicle_fmu.assembly import locked_yaw_stiffnesses

    rows = []
    cases = [("Model I", "model-1-set-2", "Table 7.5", a, {"k_ppsi": k}) for a, k in THESIS_TABLE_7_5.items()]
    cases += [("Model II", "model-2-set-2", "Table 7.6", a, {"k_ppsi": k, "ke3": e})
              for a, (k, e) in THESIS_TABLE_7_6.items()]
    for model, preset, table, alpha, thesis in cases:
        p = vehicle_parameters(preset, alpha=float(alpha))
        ours = {"k_ppsi": locked_yaw_stiffnesses(p, "thesis")["k_ppsi_outboard"],
                "ke3": effective_stiffnesses(p).get("ke3")}
        for name, value in thesis.items():
            scale, unit = (1e6, "MN*m") if name == "k_ppsi" else (1e9, "GN/m")
            rows.append(Row(f"{name}, {model}, alpha = {alpha:g}", f"{table}, Eq. (7-{'2' if model == 'Model I' else '3'}b)",
                            value / scale, ours[name] / scale, 0.5 * TABLE_7_5_6_UNITS[name] / scale, unit,
                            TABLE_7_5_6_NOTES.get((model, name, alpha), "")))
    return rows


def locked_form_critical_speeds(conicities=LOCKED_FORM_CONICITIES) -> dict:
    """Critical speeds [km/h] of both readings of the locked forms of Tables 7.7 / 7.8 against conicity.

    Returns
    -------
    dict
        ``{model: {"levers": [...], "thesis": [...]}}`` for Model I (alpha = 30) and Model II
        (alpha = 140), Set 2, no secondary yaw damping; None where stable to 540 km/h.
    """
    from bogie.analysis.stability import critical_speed
    from vehicle_fmu.assembly import LOCKED_FORMS, build_vehicle

    out = {}
    for model, preset, alpha in LOCKED_FORM_CASES:
        p = vehicle_parameters(preset, alpha=alpha)
        out[model] = {form: [critical_speed(build_vehicle(p, "locked", form), lam, classify=False).critical_speed_kmh
                             for lam in conicities] for form in LOCKED_FORMS}
    return out


def fig_7_15_alpha_sensitivity(alphas=FIG_7_15_ALPHAS, conicities=FIG_7_15_CONICITIES) -> dict:
    """Model I locked critical speed [km/h] over alpha with ke held (Eq. 7-2b), both readings.

    Returns
    -------
    dict
        ``{form: array (len(conicities), len(alphas))}``.
    """
    from bogie.analysis.stability import critical_speed
    from vehicle_fmu.assembly import LOCKED_FORMS, build_vehicle

    out = {}
    for form in LOCKED_FORMS:
        grid = [[critical_speed(build_vehicle(vehicle_parameters("model-1-set-2", alpha=a), "locked", form), lam,
                                classify=False).critical_speed_kmh for a in alphas] for lam in conicities]
        out[form] = np.array([[np.nan if v is None else v for v in row] for row in grid])
    return out


def locked_forms_markdown() -> str:
    """The README's locked-forms tables (Tables 7.5 / 7.6, both readings' stiffnesses and critical speeds)."""
    from vehicle_fmu.assembly import locked_yaw_stiffnesses

    lines = [markdown_table(locked_form_table_rows()), "",
             "| form (Set 2) | alpha | k_ppsi a wheelset [MN*m] | k_spsi a bogie, levers [MN*m] | "
             "k_spsi a bogie, thesis [MN*m] |", "|---|---|---|---|---|"]
    for model, preset, alpha in LOCKED_FORM_CASES:
        p = vehicle_parameters(preset, alpha=alpha)
        lv, th = locked_yaw_stiffnesses(p, "levers"), locked_yaw_stiffnesses(p, "thesis")
        lines.append(f"| {model} | {alpha:g} | {th['k_ppsi_outboard'] / 1e6:.4g} | {lv['k_spsi'] / 1e6:.4g} "
                     f"(= k_ppsi/{lv['alpha']:.4g}) | {th['k_spsi'] / 1e6:.4g} (= k_ppsi/{th['alpha']:.4g}) |")
    speeds = locked_form_critical_speeds()

    def kmh(v):
        return "stable" if v is None else f"{v:.1f}"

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
    lines += ["", "| Model I, ke held | " + " | ".join(f"alpha = {a:g}" for a in FIG_7_15_ALPHAS)
              + " | spread |", "|---|" + "---|" * (len(FIG_7_15_ALPHAS) + 1)]
    for form, grid in sens.items():
        for lam, row in zip(FIG_7_15_CONICITIES, grid):
            spread = (np.nanmax(row) - np.nanmin(row)) / np.nanmin(row)
            lines.append(f"| {form}, conicity {lam:g} | " + " | ".join(kmh(None if np.isnan(v) else v) for v in row)
                         + f" | {100 * spread:.1f} % |")
    return "\n".join(lines)


def markdown_table(rows=None) -> str:
    rows = validation_rows() if rows is None else rows
    lines = ["| quantity | thesis | ours | unit | source | agrees | note |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r.quantity} | {r.thesis:.6g} | {r.ours:.6g} | {r.unit} | {r.source} | "
                     f"{'yes' if r.agrees else '**no**'} | {r.note} |")
    return "\n".join(lines)


if __name__ == "__main__":  # pragma: no cover
    import sys

    print(locked_forms_markdown() if "--locked-forms" in sys.argv[1:] else markdown_table())
