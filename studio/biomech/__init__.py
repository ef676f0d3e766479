"""Biomechanics comparison: Fasano-Franceschini tests, the thesis's arm and gait pipelines, reports.

Public API: `fasano_franceschini`, `thesis_table_significance` (see the submodules for the rest).
"""

from studio.biomech.ff import FFResult, fasano_franceschini
from studio.biomech.significance import thesis_table_significance

__all__ = ["FFResult", "fasano_franceschini", "thesis_table_significance"]
