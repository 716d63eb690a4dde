"""Shared fixtures. The FMU tier builds every FMU exactly once per test session."""

import pytest


@pytest.fixture(scope="session")
def built_fmus(tmp_path_factory):
    """All six FMUs built once per session: {model name: path}."""
    from bogie.cosim.build import build_fmus

    dest = tmp_path_factory.mktemp("fmus")
    return build_fmus(dest)


@pytest.fixture(scope="session")
def fmu_dir(built_fmus):
    """Folder holding the built FMUs."""
    return next(iter(built_fmus.values())).parent
