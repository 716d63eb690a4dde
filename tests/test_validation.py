"""The README's validation table: each row's agreement with the thesis (half a unit of the printed digit),
and our numbers of the rows that do not agree pinned as regression values."""
from pathlib import Path

import pytest

from bogie.verification.validation import markdown_table, validation_rows
from bogie_core.contracts import interface_table_markdown

# Rows that do not reproduce the thesis to half a unit of its printed digit, each explained in the README's
# validation section (a near miss of a few hundredths of a percent is reported as it comes out).
KNOWN_DISAGREEMENTS = {
    "linkage yaw stiffness on the wheelset, Model I",  # 30.1443 against 30.15: 0.019 % off
    "linkage yaw stiffness on the bogie frame, Model II",  # 113.745 against 113.75: 0.0047 % off
    "zeta_bar, model-1-set-1",  # 0.0072491 against 0.0073: 0.7 % off
    "zeta_bar, model-2-set-1", "zeta_bar, model-2-set-2",  # Eq. (4-27) as printed (shared/thesis/README.md)
    "F_E M_psi_w1, Model I, l1 = 0.945, l3 = 0.81",  # 19.22137 against 19.2213: 4e-4 % off
    "F_E M_psi_w1, Model I, l1 = 1.155, l3 = 0.99", "F_E M_psi_TL, Model I, l1 = 1.155, l3 = 0.99",
    "F_E M_psi_TL, Model II, l1 = 0.99", "F_E M_psi_TL, Model II, l1 = 0.81",
} | {f"Model I weighted rms at {p}, 200 km/h, lambda = 0.1" for p in "ABCDE"}  # Sec. 5.3.1 open question

# Our values of the rows that disagree, pinned as regression values (computed at commit "Validation: ...").
# They are deterministic (fixed grids, no random numbers), so they move only when the model or the analysis
# changes; rel 1e-6 allows for BLAS and platform round-off (observed ~1e-12) and catches any real change,
# e.g. the ride rms doubling.
REGRESSION = {
    "linkage yaw stiffness on the wheelset, Model I": 30.144303797468357,
    "linkage yaw stiffness on the bogie frame, Model II": 113.74468085106383,
    "zeta_bar, model-1-set-1": 0.007249081059555898,
    "zeta_bar, model-2-set-1": 0.0031263214727448017,
    "zeta_bar, model-2-set-2": 0.019712450329989136,
    "F_E M_psi_w1, Model I, l1 = 0.945, l3 = 0.81": 19.221373224278953,
    "F_E M_psi_w1, Model I, l1 = 1.155, l3 = 0.99": -18.335899876805897,
    "F_E M_psi_TL, Model I, l1 = 1.155, l3 = 0.99": 7.011055219576927,
    "F_E M_psi_TL, Model II, l1 = 0.99": 1.259030080529861,
    "F_E M_psi_TL, Model II, l1 = 0.81": -1.3249314556338359,
    "Model I weighted rms at A, 200 km/h, lambda = 0.1": 47.92753891875137,
    "Model I weighted rms at B, 200 km/h, lambda = 0.1": 38.078868037494836,
    "Model I weighted rms at C, 200 km/h, lambda = 0.1": 12.811599103486467,
    "Model I weighted rms at D, 200 km/h, lambda = 0.1": 31.982009750361488,
    "Model I weighted rms at E, 200 km/h, lambda = 0.1": 41.66113548429847,
}


@pytest.fixture(scope="module")
def rows():
    return validation_rows()


def test_each_row_agrees_or_is_a_known_disagreement(rows):
    assert len({r.quantity for r in rows}) == len(rows) == 31
    for r in rows:
        within = abs(r.ours - r.thesis) <= r.tolerance * (1 + 1e-9)
        assert r.tolerance == pytest.approx(0.5 * 10.0 ** -len(r.printed.split("e")[0].split(".")[-1])
                                            * (10.0 ** int(r.printed.split("e")[1]) if "e" in r.printed else 1.0))
        assert within == r.agrees, r.quantity
        assert r.agrees == (r.quantity not in KNOWN_DISAGREEMENTS), (r.quantity, r.printed, r.ours)


def test_disagreeing_rows_are_pinned(rows):
    ours = {r.quantity: r.ours for r in rows if not r.agrees}
    assert set(ours) == set(REGRESSION)
    for name, value in REGRESSION.items():
        assert ours[name] == pytest.approx(value, rel=1e-6), name


def test_markdown_table_has_a_line_per_row(rows):
    assert markdown_table(rows).count("\n") == len(rows) + 1


def test_readme_validation_table_is_current(rows):
    # the README's table is this module's output (regenerate with `python -m bogie.verification.validation`)
    readme = (Path(__file__).resolve().parent.parent / "README.md").read_text()
    assert markdown_table(rows) in readme


def test_readme_interface_tables_are_current():
    # the README's interface tables are generated from bogie_core.contracts; regenerate with `python -m bogie_core`
    readme = (Path(__file__).resolve().parent.parent / "README.md").read_text()
    assert interface_table_markdown().strip() in readme
