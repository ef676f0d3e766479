"""Learning from demonstration over arrays of named signals: GMM/EM, GMR, impedance learning, SEDS.

`lfd` knows nothing of robots or tasks; it imports only numpy, scipy, scikit-learn, numba and tqdm.
Units are SI (m, s, N, N/m); files in mm etc. are converted when read.
"""

from lfd.demonstrations import (Demonstration, PerformanceDifferential, Signal, SignalMapping, consecutive,
                                filtered_derivative, read_demonstration, simultaneous, stack,
                                write_demonstration)
from lfd.errors import LfdInputError
from lfd.evaluation import (ForceComparison, LeaveOneOut, TTest, VarianceStatistics, force_comparison,
                            leave_one_out, t_test, variance_statistics)
from lfd.gmm import FitReport, GaussianMixture, SelectionRow, fit_gmm, select_n_components
from lfd.gmr import GMR
from lfd.impedance import ImpedanceModel
from lfd.model_file import FORMAT, VERSION, LearntModel, load_model, model_from_dict, save_model
from lfd.seds import SEDS, StabilityReport, check_stability, fit_seds

__all__ = [
    "Demonstration", "PerformanceDifferential", "Signal", "SignalMapping", "consecutive", "filtered_derivative",
    "read_demonstration", "simultaneous", "stack", "write_demonstration", "LfdInputError", "ForceComparison",
    "LeaveOneOut", "TTest", "VarianceStatistics", "force_comparison", "leave_one_out", "t_test",
    "variance_statistics", "FitReport", "GaussianMixture", "SelectionRow", "fit_gmm", "select_n_components",
    "GMR", "ImpedanceModel", "FORMAT", "VERSION", "LearntModel", "load_model", "model_from_dict", "save_model",
    "SEDS", "StabilityReport", "check_stability", "fit_seds",
]
