"""Echo State Networks in JAX (sec. 2 of the paper): pure functions, vmapped over seeds.

Knows nothing of robots: inputs (T, n_inputs) and integer classes (T,) in, confusion
counts and error rates out.
"""

from .config import (Architecture, Hyperparameters, ReservoirConfigError, hyperparameter_grid,
                     validate_architecture, validate_hyperparameters)
from .crossval import (as_grid, cross_validate, cv_predictions, fit_readouts, fold_bounds, make_reservoirs,
                       predict)
from .metrics import rates
from .network import Reservoir, harvest, make_reservoir, recurrent_weights, spectral_radius
from .nested import NestedResult, Readout, nested_cross_validate
from .readout import Task, UnderdeterminedWarning, fisher_relabel, winner_take_all

__all__ = ["Architecture", "Hyperparameters", "ReservoirConfigError", "Reservoir", "Task",
           "as_grid", "cross_validate", "fit_readouts", "fold_bounds", "predict", "cv_predictions", "fisher_relabel",
           "harvest",
           "hyperparameter_grid", "make_reservoir", "nested_cross_validate", "NestedResult", "Readout",
           "UnderdeterminedWarning", "make_reservoirs", "rates", "recurrent_weights",
           "spectral_radius", "validate_architecture", "validate_hyperparameters", "winner_take_all"]
