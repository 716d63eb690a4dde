"""Build the FMUs from the sources into ``fmus/`` (``bogie build-fmus``).

Each FMU is a pythonfmu 0.7.0 co-simulation FMU whose resources hold its slave
script, its own physics package and the interface contracts, so it runs
outside this checkout (it still needs a host Python with numpy and scipy).
Every slave script has a unique module name: pythonfmu FMUs share the host's
interpreter, and two FMUs with the same script name would run one script.

After pythonfmu, :func:`bogie.cosim.model_description.finish_fmu` completes each
FMU for exchange with other tools (issue 8): units, honest initial values,
output dependencies and DefaultExperiment in modelDescription.xml from the
contract, ``documentation/index.html``, a dependency check that says what is
missing, and the Linux binary patched to load and exit cleanly in hosts that
are not Python (:mod:`bogie.cosim.fmu_binary`).
"""
from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DEFAULT_DEST = ROOT / "fmus"

# model name -> (slave script, shipped package folders)
FMU_SOURCES = {
    "BogieVehicle": ("vehicle_fmu/vehicle_slave.py", ("vehicle_fmu", "bogie_core")),
    "BogieTrack": ("track_fmu/track_slave.py", ("track_fmu", "bogie_core")),
    "ControllerCurveDetection": ("controller_fmu/curve_detection_slave.py", ("controller_fmu", "bogie_core")),
    "ControllerAlwaysLocked": ("controller_fmu/always_locked_slave.py", ("controller_fmu", "bogie_core")),
    "ControllerAlwaysFree": ("controller_fmu/always_free_slave.py", ("controller_fmu", "bogie_core")),
    "ControllerCurvaturePreview": ("controller_fmu/curvature_preview_slave.py", ("controller_fmu", "bogie_core")),
}
CONTROLLERS = tuple(n for n in FMU_SOURCES if n.startswith("Controller"))


def fmu_variables(name: str) -> tuple:
    """Every variable of FMU ``name`` (a key of :data:`FMU_SOURCES`): its contract and extra parameters."""
    from bogie_core.contracts import CONTROLLER, TRACK, VEHICLE

    if name == "BogieTrack":
        return TRACK
    if name == "BogieVehicle":
        return VEHICLE
    from controller_fmu.controllers import CONTROLLERS as CONTROLLER_LOGIC

    return CONTROLLER + CONTROLLER_LOGIC[name].extra_parameters  # as the slave declares them (slave_base)


def default_experiment() -> tuple:
    """(start, stop, step) of the default scenario [s]: the DefaultExperiment of every FMU."""
    from bogie.cosim.scenarios import default_scenario

    system = default_scenario()
    return system.start_time, system.stop_time, system.step_size


def build_fmu(name: str, dest: str | Path = DEFAULT_DEST) -> Path:
    """Build FMU ``name`` (a key of :data:`FMU_SOURCES`) into ``dest``; returns the .fmu path."""
    from bogie_core.errors import UnknownNameError

    if name not in FMU_SOURCES:
        raise UnknownNameError(f"unknown FMU {name!r}; choose from {', '.join(FMU_SOURCES)}")
    script, packages = FMU_SOURCES[name]
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    path = build_script_fmu(ROOT / script, dest, [ROOT / p for p in packages], canGetAndSetFMUstate=True,
                            canSerializeFMUstate=True)
    from bogie.cosim.model_description import finish_fmu
    from fmpy import read_model_description

    description = read_model_description(str(path), validate=False).description or ""
    return finish_fmu(path, fmu_variables(name), default_experiment(), description)


def build_script_fmu(script, dest, project_files, **options) -> Path:
    """pythonfmu's ``FmuBuilder.build_FMU`` of ``script`` into ``dest``, leaving ``sys.path`` as it was (the
    builder puts the script's folder on it)."""
    import sys

    from pythonfmu.builder import FmuBuilder

    saved = list(sys.path)
    try:
        return FmuBuilder.build_FMU(script, dest=dest, project_files=project_files, **options)
    finally:
        sys.path[:] = saved


def build_fmus(dest: str | Path = DEFAULT_DEST, names=None) -> dict:
    """Build every FMU (or ``names``); returns {name: path}."""
    return {n: build_fmu(n, dest) for n in (names or FMU_SOURCES)}
