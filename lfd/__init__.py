"""Learning from demonstration over arrays of named signals: GMM/EM, GMR, impedance learning, SEDS.

Fitting has one shape: `fit_gmm`, `ImpedanceModel.fit` and `fit_seds` return the learnt model,
always; the estimators `GMMEstimator`, `ImpedanceEstimator` and `SEDSEstimator` (scikit-learn
style) return self from `fit` and hold `model_` and `report_` (a `FitReport`). A fit that stops at
its iteration limit warns `ConvergenceWarning`.

`lfd` knows nothing of robots or tasks; it imports only numpy, scipy, scikit-learn, numba and tqdm.
Units are SI (m, s, N, N/m); files in mm etc. are converted when read.
"""

# Loaded on first use (like `haptics`): reading a unit or a demonstration file must not pay for numba,
# scikit-learn and scipy (about 1 s of a session's start-up).
_LAZY = {
    "demonstrations": ("Demonstration", "PerformanceDifferential", "Signal", "SignalMapping", "consecutive",
                       "filtered_derivative", "read_demonstration", "simultaneous", "stack", "write_demonstration"),
    "errors": ("ConvergenceWarning", "LfdInputError"),
    "evaluation": ("ForceComparison", "LeaveOneOut", "TTest", "VarianceStatistics", "force_comparison",
                   "leave_one_out", "t_test", "variance_statistics"),
    "gmm": ("FitReport", "GaussianMixture", "GMMEstimator", "SelectionRow", "fit_gmm", "select_n_components"),
    "gmr": ("GMR",),
    "impedance": ("ImpedanceEstimator", "ImpedanceModel"),
    "model_file": ("FORMAT", "VERSION", "LearntModel", "load_model", "model_from_dict", "save_model"),
    "seds": ("SEDS", "SEDSEstimator", "StabilityReport", "check_stability", "fit_seds", "reproduction_error"),
}
_MODULE_OF = {name: module for module, names in _LAZY.items() for name in names}
__all__ = [*_MODULE_OF, "synthetic"]


def __getattr__(name):
    import importlib

    if name == "synthetic":
        value = importlib.import_module(".synthetic", __name__)
    elif name in _MODULE_OF:
        value = getattr(importlib.import_module(f".{_MODULE_OF[name]}", __name__), name)
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
