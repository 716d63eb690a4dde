"""The README's validation table: every row we claim agrees does agree (thesis values, stated tolerances)."""
from bogie.verification.validation import markdown_table, validation_rows

# Rows that do not reproduce the thesis, each explained in the README's validation section.
KNOWN_DISAGREEMENTS = {
    "zeta_bar, model-2-set-1", "zeta_bar, model-2-set-2",  # Eq. (4-27) as printed (shared/thesis/README.md)
    "F_E M_psi_w1, Model I, l1 = 1.155, l3 = 0.99", "F_E M_psi_TL, Model I, l1 = 1.155, l3 = 0.99",
    "F_E M_psi_TL, Model II, l1 = 0.99", "F_E M_psi_TL, Model II, l1 = 0.81",
} | {f"Model I weighted rms at {p}, 200 km/h, lambda = 0.1" for p in "ABCDE"}  # Sec. 5.3.1 open question


def test_validation_table():
    rows = validation_rows()
    disagree = {r.quantity for r in rows if not r.agrees}
    assert disagree == KNOWN_DISAGREEMENTS
    assert markdown_table(rows).count("\n") == len(rows) + 1


def test_readme_interface_tables_are_current():
    # the README's interface tables are generated from bogie_core.contracts; regenerate with `python -m bogie_core`
    from pathlib import Path

    from bogie_core.contracts import interface_table_markdown

    readme = (Path(__file__).resolve().parent.parent / "README.md").read_text()
    assert interface_table_markdown().strip() in readme
