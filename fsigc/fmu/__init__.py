"""The quadrotor plant as a co-simulation FMU (FMI 2.0 and 3.0): build, locate, describe.

The C sources live in ``fmus/`` at the repository root; :func:`fmu_path` builds the FMU on
first use and is how the rest of the package finds it. :mod:`fsigc.fmu.variables` holds the
variable names, :mod:`fsigc.fmu.plant` the one fmpy loop that steps the plant (the
co-simulation master and :mod:`fsigc.fmu.reference` both use it; imported on demand, so that
this package loads without fmpy).

The names below are imported from their sub-modules on first use, so that e.g. ``fsigc fmu
info`` (:mod:`fsigc.fmu.info`) does not load the build machinery.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from fsigc.fmu.build import BuildResult, FMUBuildError, build_fmu, build_fmus
    from fsigc.fmu.info import describe
    from fsigc.fmu.locate import fmu_path

__all__ = ["BuildResult", "FMUBuildError", "build_fmu", "build_fmus", "describe", "fmu_path"]

_HOME = {
    "BuildResult": "fsigc.fmu.build",
    "FMUBuildError": "fsigc.fmu.build",
    "build_fmu": "fsigc.fmu.build",
    "build_fmus": "fsigc.fmu.build",
    "describe": "fsigc.fmu.info",
    "fmu_path": "fsigc.fmu.locate",
}


def __getattr__(name: str) -> Any:
    try:
        module = _HOME[name]
    except KeyError:
        raise AttributeError(f"module 'fsigc.fmu' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
