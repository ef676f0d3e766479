"""Plain verdict sentences a researcher can quote, for a whole data set and for voxels.

    no evidence of a difference at α = 0.05 (permutation p = 0.41, 1000 permutations)

A permutation p-value is never shown below 1/(B + 1) without saying why (the R package's exact
p-value is randomised and can be); when the design cannot reach α at all (3 + 3 trials permuted
as whole trials have only 20 distinct relabellings), the sentence says so.
"""

from __future__ import annotations

DISPLACEMENT_WORDS = {
    "h2e": "H2E (hand to elbow: where the elbow is relative to the hand)",
    "e2s": "E2S (elbow to shoulder: where the shoulder is relative to the elbow)",
}
DISPLACEMENT_SHORT = {"h2e": "H2E (hand to elbow)", "e2s": "E2S (elbow to shoulder)"}


def p_text(p: float, permutations: int, conservative: float | None = None) -> str:
    """"p = 0.41", with a note when p lies below the 1/(B + 1) a count of B can show."""
    floor = 1 / (permutations + 1)
    text = f"p = {p:.3g}"
    if p < floor:
        text += (f" (randomised exact p-value, below 1/(B + 1) = {floor:.3g}, the smallest a count "
                 f"over {permutations} permutations shows"
                 + (f"; conservative p = {conservative:.3g})" if conservative is not None else ")"))
    return text


def unreachable_note(smallest_p: float | None, alpha: float, units: str = "") -> str:
    """"" or a warning that p can never fall to alpha with this design."""
    if smallest_p is None or smallest_p <= alpha:
        return ""
    where = f" with {units}" if units else ""
    return (f"p can never fall below {smallest_p:.3g}{where}, so this test cannot show a "
            f"difference at α = {alpha:g}")


def whole_set_sentence(alpha: float, *, p: float | None = None, permutations: int = 0,
                       conservative: float | None = None, table=None,
                       smallest_p: float | None = None, units: str = "") -> str:
    """One sentence for a two-sample test: from the permutation p-value when there is one,
    else from the thesis table's verdict (`significance.TableVerdict`), else none."""
    if p is not None:
        different = p <= alpha
        basis = f"permutation {p_text(p, permutations, conservative)}, {permutations} permutations"
    elif table is not None and table.critical_zn is not None:
        different = not table.similar
        basis = f"thesis table: {table.reason()}"
    else:
        return "no verdict: give --permutations B for a permutation p-value"
    head = (f"the two samples differ at α = {alpha:g}" if different
            else f"no evidence of a difference at α = {alpha:g}")
    note = "" if different else unreachable_note(smallest_p, alpha, units)
    return f"{head} ({basis})" + (f"; but {note}" if note else "")


def voxel_sentence(which: str, n_similar: int, n_measurable: int, alpha: float, method: str,
                   smallest_p: float | None = None, units: str = "") -> str:
    """e.g. "H2E (hand to elbow): no evidence of a difference in 12 of 20 measurable voxels
    (60.0 %) at α = 0.05 (1000 permutations by trial, no correction)"."""
    name = DISPLACEMENT_SHORT[which]
    if not n_measurable:
        return f"{name}: no measurable voxel, no verdict"
    share = 100 * n_similar / n_measurable
    sentence = (f"{name}: no evidence of a difference in {n_similar} of {n_measurable} measurable "
                f"voxels ({share:.1f} %) and a difference in {n_measurable - n_similar}, "
                f"at α = {alpha:g} ({method})")
    note = unreachable_note(smallest_p, alpha, units)
    return sentence + (f"; but {note}" if note else "")
