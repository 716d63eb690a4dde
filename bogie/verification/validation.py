"""The project's numbers next to the thesis's published ones (the README's validation table).

``python -m bogie.verification.validation`` prints the table in Markdown; ``tests/test_validation.py``
runs it so the table cannot rot.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bogie.units import KMH, MG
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
    ride = ride_response(build_vehicle(vehicle_parameters("model-1-set-2", {"c_spsi": 1e6})), 200.0 * KMH, 0.1)
    for point, val in zip("ABCDE", (8.85, 7.58, 5.97, 9.02, 10.47)):
        rows.append(Row(f"Model I weighted rms at {point}, 200 km/h, lambda = 0.1", "Sec. 5.3.1", val,
                        ride.weighted_rms[point] / MG, 0.005, "mg", "open question, see README"))
    return rows


def markdown_table(rows=None) -> str:
    rows = validation_rows() if rows is None else rows
    lines = ["| quantity | thesis | ours | unit | source | agrees | note |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r.quantity} | {r.thesis:.6g} | {r.ours:.6g} | {r.unit} | {r.source} | "
                     f"{'yes' if r.agrees else '**no**'} | {r.note} |")
    return "\n".join(lines)


if __name__ == "__main__":  # pragma: no cover
    print(markdown_table())
