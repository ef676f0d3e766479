"""Learning from demonstration over arrays of named signals: GMM/EM, GMR, impedance learning, SEDS.

Fitting has one shape: `fit_gmm`, `ImpedanceModel.fit` and `fit_seds` return the learnt model,
always; the estimators `GMMEstimator`, `ImpedanceEstimator` and `SEDSEstimator` (scikit-learn
style) return self from `fit` and hold `model_` and `report_` (a `FitReport`). A fit that stops at
its iteration limit warns `ConvergenceWarning`.

`lfd` knows nothing of robots or tasks; it imports only numpy, scipy, scikit-learn, numba and tqdm.
Units are SI (m, s, N, N/m); files in mm etc. are converted when read.
"""

from lfd.demonstrations import (Demonstration, PerformanceDifferential, Signal, SignalMapping, consecutive,
                                filtered_derivative, read_demonstration, simultaneous, stack,
                                write_demonstration)
from lfd.errors import ConvergenceWarning, LfdInputError
from lfd.evaluation import (ForceComparison, LeaveOneOut, TTest, VarianceStatistics, force_comparison,
                            leave_one_out, t_test, variance_statistics)
from lfd.gmm import FitReport, GaussianMixture, GMMEstimator, SelectionRow, fit_gmm, select_n_components
from lfd.gmr import GMR
from lfd.impedance import ImpedanceEstimator, ImpedanceModel
from lfd.model_file import FORMAT, VERSION, LearntModel, load_model, model_from_dict, save_model
from lfd import synthetic
from lfd.seds import SEDS, SEDSEstimator, StabilityReport, check_stability, fit_seds, reproduction_error

__all__ = [
    "Demonstration", "PerformanceDifferential", "Signal", "SignalMapping", "consecutive", "filtered_derivative",
    "read_demonstration", "simultaneous", "stack", "write_demonstration", "ConvergenceWarning", "LfdInputError",
    "ForceComparison",
    "LeaveOneOut", "TTest", "VarianceStatistics", "force_comparison", "leave_one_out", "t_test",
    "variance_statistics", "FitReport", "GaussianMixture", "GMMEstimator", "SelectionRow", "fit_gmm",
    "select_n_components", "GMR", "ImpedanceEstimator", "ImpedanceModel", "FORMAT", "VERSION", "LearntModel", "load_model", "model_from_dict", "save_model",
    "SEDS", "SEDSEstimator", "StabilityReport", "check_stability", "fit_seds", "reproduction_error", "synthetic",
]
