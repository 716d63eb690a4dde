"""The results table: its columns, CSV text of the values, reading it back, Parquet, and resuming a run.

One tidy table per study (``results.csv``): a row per case with its case id, its axis values, its
figures and an ``error`` column. Rows are appended as cases finish, so an interrupted run resumes
where it stopped (:func:`open_table`).
"""
from __future__ import annotations

import csv
import fcntl
import json
import math
import os
from pathlib import Path

from bogie.studies.schema import ANALYSES, Study
from bogie_core.errors import StudyError

RESULTS_CSV = "results.csv"
RESULTS_PARQUET = "results.parquet"
STUDY_JSON = "study.json"
#: The lock a running study holds on its output folder (an advisory flock; the file itself stays, empty).
LOCK_FILE = ".sweep.lock"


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


def read_rows(path: Path, header: list, types: dict | None = None):
    """Rows of an existing results.csv as lists of strings (complete rows only) or None when the header differs.

    A row with another number of fields (the half-written last line of an interrupted run) is left out.
    Raises :class:`StudyError` naming the line when the file is not UTF-8 CSV or, with ``types``
    ({column: type}), when a complete row holds a value that is not of its column's type.
    """
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            reader = csv.reader(fh)
            try:
                head = next(reader)
            except StopIteration:
                return []
            if head != header:
                return None
            rows = []
            for r in reader:
                if len(r) != len(header):
                    continue
                if types:
                    for h, text in zip(header, r):
                        try:
                            _parse(text, types[h])
                        except ValueError:
                            raise StudyError(f"{path} line {reader.line_num}: {h} = {text[:40]!r} is not a "
                                             f"{types[h]}: the table is damaged; repair that line, or --restart "
                                             "to discard the results") from None
                rows.append(r)
            return rows
    except (UnicodeDecodeError, csv.Error) as exc:
        raise StudyError(f"{path} is not a results table ({type(exc).__name__}: {exc}): repair it, or --restart "
                         "to discard the results") from None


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
    with open(path, newline="", encoding="utf-8") as fh:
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
    with open(tmp, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)
    os.replace(tmp, path)


def claim_folder(out_dir: Path):
    """Lock ``out_dir`` for this run (an exclusive, non-blocking flock on :data:`LOCK_FILE`); returns the open lock.

    Two studies started at once into one folder: the second is refused here, before it touches a file
    of the first. The lock goes with the returned file object (close it, or the process ends).

    Raises
    ------
    StudyError
        The folder is in use by a study running now.
    """
    fh = open(out_dir / LOCK_FILE, "a")
    try:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        fh.close()
        raise StudyError(f"{out_dir} is in use by another study running now: wait for it to finish or use "
                         "another output folder") from None
    return fh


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
    elif study_path.is_file():  # the folder is claimed by a study (with results or not yet): only the same one may go on
        try:
            old = json.loads(study_path.read_text()).get("fingerprint")
        except (OSError, ValueError):
            old = None
        if old is not None and old != study.fingerprint():
            raise StudyError(f"{out_dir} holds results of a different study (analysis, preset, joint_b, set or "
                             "options differ): use another output folder or --restart to discard them")
    tmp = out_dir / (STUDY_JSON + ".part")
    tmp.write_text(json.dumps(study.to_dict(), indent=1, default=repr))
    os.replace(tmp, study_path)
    columns = table_columns(study)
    header = [c for c, _ in columns]
    rows = {}
    if csv_path.is_file():
        old_rows = read_rows(csv_path, header, dict(columns))
        if old_rows is None:
            raise StudyError(f"{csv_path} has other columns than this study's table: use another output folder "
                             "or --restart")
        for r in old_rows:
            if retry_failed and r[-1]:
                continue
            rows[r[0]] = r
    write_csv(csv_path, header, list(rows.values()))
    return header, rows
