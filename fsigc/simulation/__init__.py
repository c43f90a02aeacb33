"""Co-simulation of the plant FMU with the controller blocks (fmpy's hand-written loop)."""

from fsigc.simulation.errors import ControllerOutputError, SimulationError
from fsigc.simulation.estimators import (
    Estimate,
    Estimator,
    KalmanEstimator,
    PassThroughEstimator,
)
from fsigc.simulation.inner_loop import InnerLoopError
from fsigc.simulation.log import COLUMNS, SimLog
from fsigc.simulation.master import SimConfig, SimResult, Simulation, simulate
from fsigc.simulation.plant import PlantFMU

__all__ = [
    "COLUMNS",
    "ControllerOutputError",
    "Estimate",
    "Estimator",
    "InnerLoopError",
    "KalmanEstimator",
    "PassThroughEstimator",
    "PlantFMU",
    "SimConfig",
    "SimLog",
    "SimResult",
    "Simulation",
    "SimulationError",
    "simulate",
]
