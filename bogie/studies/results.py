"""The results table: its columns, CSV text of the values, reading it back, Parquet, and resuming a run.

One tidy table per study (``results.csv``): a row per case with its case id, its axis values, its
figures and an ``error`` column. Rows are appended as cases finish, so an interrupted run resumes
where it stopped (:func:`open_table`).
"""
from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path

from bogie.studies.schema import ANALYSES, Study
from bogie_core.errors import StudyError

RESULTS_CSV = "results.csv"
RESULTS_PARQUET = "results.parquet"
STUDY_JSON = "study.json"


def table_columns(study: Study) -> list:
    """Columns of the results table as (name, type): case_id, the axes, the figures, error."""
    a = ANALYSES[study.analysis]
    cols = [("case_id", "str")]
    for ax in study.axes:
        t = "str" if not ax.numeric else ("int" if ax.name == "seed" else "float")
        cols.append((ax.name, t))
    cols += [(f.name, f.type) for f in a.figures(dict(study.options), study.has_contact)]
    cols.append(("error", "str"))
    return cols


def format_value(v) -> str:
    """A figure or axis value as its CSV text (``""`` for None and non-finite floats; repr for floats)."""
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ""
    if hasattr(v, "item"):  # numpy scalars
        return format_value(v.item())
    return str(v)


def _parse(text, typ):
    """CSV text back to a value of the column type (float, int, bool, str); ``""`` is None."""
    if text == "":
        return None
    if typ == "float":
        return float(text)
    if typ == "int":
        return int(text)
    if typ == "bool":
        return text == "true"
    return text


def read_rows(path: Path, header: list):
    """Rows of an existing results.csv as lists of strings (complete rows only) or None when the header differs."""
    with open(path, newline="") as fh:
        reader = csv.reader(fh)
        try:
            head = next(reader)
        except StopIteration:
            return []
        if head != header:
            return None
        return [r for r in reader if len(r) == len(header)]


def read_results(path, study: Study | None = None) -> list:
    """A results table as a list of dicts (typed when the study is given, else floats where they parse).

    Parameters
    ----------
    path : path
        ``results.csv`` or the output folder holding it.
    study : Study, optional
    """
    path = Path(path)
    if path.is_dir():
        path = path / RESULTS_CSV
    with open(path, newline="") as fh:
        reader = csv.reader(fh)
        head = next(reader)
        rows = [r for r in reader if len(r) == len(head)]
    types = dict(table_columns(study)) if study is not None else {}

    def conv(name, text):
        if name in types:
            return _parse(text, types[name])
        if text in ("true", "false"):
            return text == "true"
        try:
            return float(text) if text != "" else None
        except ValueError:
            return text

    return [{h: conv(h, t) for h, t in zip(head, r)} for r in rows]


def write_parquet(study, rows, path) -> bool:
    try:  # optional (the dask extra): without pyarrow the CSV is the table
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return False
    types = {"float": pa.float64(), "int": pa.int64(), "bool": pa.bool_(), "str": pa.string()}
    cols = table_columns(study)
    arrays = {n: pa.array([_parse(r[i], t) for r in rows], type=types[t]) for i, (n, t) in enumerate(cols)}
    table = pa.table(arrays)
    table = table.replace_schema_metadata({"study": json.dumps(study.to_dict(), default=repr)})
    tmp = Path(str(path) + ".part")
    pq.write_table(table, tmp)
    os.replace(tmp, path)
    return True


def write_csv(path, header, rows):
    """Write a whole table atomically (a .part file, then os.replace)."""
    tmp = Path(str(path) + ".part")
    with open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)
    os.replace(tmp, path)


def open_table(study: Study, out_dir: Path, restart: bool, retry_failed: bool) -> tuple:
    """Prepare ``out_dir`` for a run and return ``(header, rows)``: the rows kept from an earlier run.

    Writes ``study.json``; with ``restart`` discards the old table, parquet file and plots first;
    refuses (:class:`StudyError`) a folder holding another study's results (other fingerprint) or
    a table with other columns; drops the failed rows when ``retry_failed``; rewrites what is kept
    (which also drops a half-written last line of an interrupted run).
    """
    csv_path, study_path = out_dir / RESULTS_CSV, out_dir / STUDY_JSON
    if restart:
        for p in [csv_path, out_dir / RESULTS_PARQUET] + sorted(out_dir.glob("*.png")):
            p.unlink(missing_ok=True)
    elif study_path.is_file() and csv_path.is_file():
        try:
            old = json.loads(study_path.read_text()).get("fingerprint")
        except (OSError, ValueError):
            old = None
        if old is not None and old != study.fingerprint():
            raise StudyError(f"{out_dir} holds results of a different study (analysis, preset, joint_b, set or "
                             "options differ): use another output folder or --restart to discard them")
    study_path.write_text(json.dumps(study.to_dict(), indent=1, default=repr))
    header = [c for c, _ in table_columns(study)]
    rows = {}
    if csv_path.is_file():
        old_rows = read_rows(csv_path, header)
        if old_rows is None:
            raise StudyError(f"{csv_path} has other columns than this study's table: use another output folder "
                             "or --restart")
        for r in old_rows:
            if retry_failed and r[-1]:
                continue
            rows[r[0]] = r
    write_csv(csv_path, header, list(rows.values()))
    return header, rows
