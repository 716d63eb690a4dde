"""The project's numbers next to the thesis's published ones (the README's validation table).

This module is the one home of the thesis's published numbers that the project is checked against
(:data:`THESIS_KE`, :data:`THESIS_LINKAGE_YAW`, :data:`THESIS_MINIMUM_CONICITIES`,
:data:`THESIS_ATTACK_ANGLE`, :data:`THESIS_TABLE_3_8`, :data:`THESIS_RIDE_RMS`); the tests read them
from here. Each is kept as printed (a string), because the printed digits set the tolerance: a row
agrees when ``|ours - thesis|`` is at most half a unit of the last printed digit (:func:`half_unit`),
the precision the printed number itself has.

``python -m bogie.verification.validation`` prints the table in Markdown; ``tests/test_validation.py``
runs it so the table cannot rot.
"""
from __future__ import annotations

from dataclasses import dataclass
from decimal import Decimal

from bogie.analysis.curving import steady_curving, unconstrained_attack_angle
from bogie.analysis.ride import ride_response
from bogie.analysis.stability import minimum_conicities
from bogie.units import KMH, MG
from vehicle_fmu.assembly import build_vehicle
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
    print(markdown_table())
