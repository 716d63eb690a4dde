"""Cases of a study: the cartesian product of its axes, each with a stable id (a hash of its resolved inputs)."""
from __future__ import annotations

import itertools

from bogie.studies.schema import ANALYSES, Study, digest


def resolved_inputs(spec, values) -> dict:
    """All inputs of a case: the analysis defaults, the fixed values, the axis values, preset and joint_b."""
    a = ANALYSES[spec["analysis"]]
    d = dict(a.inputs)
    d.update(spec["fixed"])
    d.update(values)
    d.setdefault("preset", spec["preset"])
    if a.joint_b:
        d.setdefault("joint_b", spec["joint_b"] or "free")
    return d


def case_id(study_or_spec, values: dict) -> str:
    """Stable id of a case: the first 12 hex digits of a SHA-256 of all its resolved inputs.

    The hash covers the analysis, preset, joint B, fixed values, options (with their
    defaults) and the case's axis values, so the same case gets the same id in any
    study file, and changing any input gives a new id.
    """
    spec = study_or_spec.spec() if isinstance(study_or_spec, Study) else study_or_spec
    key = {"analysis": spec["analysis"], "inputs": resolved_inputs(spec, values), "options": spec["options"]}
    return digest(key)[:12]


def expand_cases(study: Study) -> list:
    """The cases of a study: the cartesian product of its axes.

    Returns
    -------
    list of dict
        ``{"case_id": str, "index": int, "values": {axis name: value}}`` in a
        deterministic order (the first axis varies slowest, the last fastest).
    """
    spec = study.spec()
    names = study.axis_names
    out = []
    for i, combo in enumerate(itertools.product(*(a.values for a in study.axes))):
        values = dict(zip(names, combo))
        out.append({"case_id": case_id(spec, values), "index": i, "values": values})
    return out
