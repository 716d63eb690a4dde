"""Parameter studies at scale (``bogie sweep STUDY``) and the built-in studies (``bogie sweep --list``).

A *study* (a TOML or JSON file, see ``docs/sweeps.md`` and ``bogie sweep --help``) names an analysis, a
base preset, fixed values and the axes to sweep; each ``*.toml`` file of this folder is a built-in one
(its name on the command line is the file stem). The modules, one job each:

- :mod:`~bogie.studies.axes`: the one axis parser (a list, or a range with an explicit ``log``);
- :mod:`~bogie.studies.schema`: the analyses, inputs and figures; :func:`validate_study` (every
  problem at once), :func:`load_study` / :func:`study_from_dict` (a frozen :class:`Study`);
- :mod:`~bogie.studies.cases`: :func:`expand_cases` (the cartesian product, a stable id per case);
- :mod:`~bogie.studies.runners`: :func:`run_case` / :func:`run_cases` (picklable, never raise);
- :mod:`~bogie.studies.results`: the table's columns, reading it back, Parquet, resuming;
- :mod:`~bogie.studies.executors`: the one executor path through :mod:`concurrent.futures` (a local
  process pool with crash quarantine, Dask through ``Client.get_executor()``, in-process);
- :mod:`~bogie.studies.run`: :func:`run_study`; :mod:`~bogie.studies.plots`: line and contour plots.
"""
from __future__ import annotations

from bogie.studies.axes import Axis
from bogie.studies.cases import case_id, expand_cases
from bogie.studies.results import read_results, table_columns
from bogie.studies.run import SweepResult, run_study
from bogie.studies.runners import run_case, run_cases
from bogie.studies.schema import (
    ANALYSES,
    Study,
    builtin_studies,
    load_study,
    resolve_study,
    study_from_dict,
    validate_study,
)
from bogie_core.errors import StudyError

__all__ = [
    "ANALYSES", "Axis", "Study", "StudyError", "SweepResult", "validate_study", "study_from_dict", "load_study",
    "resolve_study", "builtin_studies", "expand_cases", "case_id", "run_case", "run_cases", "run_study",
    "table_columns", "read_results",
]
