"""The project's one error hierarchy (python-control style: each class also subclasses a builtin).

Every error raised on purpose derives from :class:`BogieError`, so a caller (the CLI prints it as one line and
exits with status 2) tells ours from a bug by class, never by module name. Errors about bad values carry the
list of every problem found (FMPy's validators' style), so a user sees all of them at once.

======================== ================================ ==============================================
class                    also a                           raised when
======================== ================================ ==============================================
``BogieError``           ``Exception``                    (root; never raised itself)
``ParameterError``       ``ValueError``                   a value is invalid (parameters, inputs,
                                                          spectra, controller settings, CLI options)
``RouteError``           ``ParameterError``               a route or its geometry is invalid
``SystemDescriptionError`` ``ParameterError``             a co-simulation system (SSP, components,
                                                          connections, an FMU's interface) is invalid
``StudyError``           ``ParameterError``               a parameter-study file or its results folder
``UnknownNameError``     ``LookupError``                  an unknown preset, parameter, FMU or signal
``ModelError``           ``RuntimeError``                 the model cannot be assembled or solved
``InstabilityError``     ``ArithmeticError``              a time-domain response grows without bound
``CoSimulationError``    ``RuntimeError``                 an FMU failed during a run
``DependencyError``      ``ImportError``                  an optional tool (Ecos, Dask) is unavailable
======================== ================================ ==============================================

Pure Python: this module imports nothing.
"""
from __future__ import annotations

__all__ = ["BogieError", "ParameterError", "RouteError", "SystemDescriptionError", "StudyError",
           "UnknownNameError", "ModelError", "InstabilityError", "CoSimulationError", "DependencyError"]


class BogieError(Exception):
    """Root of every error this project raises on purpose."""


class ParameterError(BogieError, ValueError):
    """One or more values are invalid.

    Parameters
    ----------
    problems : str or iterable of str
        Every problem found; each names its culprit.
    context : str, optional
        What was checked (a file, a system, a study), named at the head of the message.

    Attributes
    ----------
    problems : list of str
    context : str
    """

    def __init__(self, problems, context: str = ""):
        if isinstance(problems, str):
            problems = [problems]
        self.problems = [str(p) for p in problems]
        self.context = context
        super().__init__(self._message())

    def _message(self) -> str:
        if len(self.problems) == 1 and not self.context:
            return self.problems[0]
        if not self.context:
            return "; ".join(self.problems)
        n = len(self.problems)
        return f"{self.context}: {n} problem{'s' if n != 1 else ''}:\n  - " + "\n  - ".join(self.problems)


class RouteError(ParameterError):
    """A route, a route section or the geometry built from it is invalid."""


class SystemDescriptionError(ParameterError):
    """A co-simulation system (SSP file, components, parameters, connections, an FMU's interface) is invalid."""


class StudyError(ParameterError):
    """A parameter-study file, one of its cases, or its results folder is invalid (nothing was run).

    Parameters
    ----------
    problems : str or iterable of str
    source : str, optional
        The study file, named in the message.
    """

    def __init__(self, problems, source=None):
        self.source = source
        super().__init__(problems, f"study {source}" if source else "study")


class UnknownNameError(BogieError, LookupError):
    """An unknown preset, parameter, vehicle type, FMU or signal name."""

    def __str__(self):  # LookupError/KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class ModelError(BogieError, RuntimeError):
    """The model cannot be assembled or solved (singular system, bad topology)."""


class InstabilityError(BogieError, ArithmeticError):
    """A time-domain response grows without bound (unstable vehicle)."""


class CoSimulationError(BogieError, RuntimeError):
    """An FMU failed during a co-simulation run; the message names the component, the time and its reason."""


class DependencyError(BogieError, ImportError):
    """An optional tool (Ecos, Dask, ...) is not installed or cannot start."""
