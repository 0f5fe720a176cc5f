"""The editing study's analysis defaults, in a module that imports nothing: the statistics take
them from here, and ``translucency analyze user-study``'s parser reads them for its help texts
and choices without loading pandas or SciPy.

The column names are the trials table's (DESIGN.md).
"""

__all__ = [
    "DVS",
    "LIKERT",
    "CONDITION",
    "SUBJECT",
    "PAIR_KEYS",
    "WILCOXON_METHODS",
    "WILCOXON_METHOD",
    "LOG_CONDITION",
    "RENDER",
    "RENDER_SEED",
]

#: The repeated-measures ANOVA's variables: the perceptual error and the time (those empty in a task left out).
DVS = ("error", "time_s")
#: The 1..7 rating of the Wilcoxon signed-rank test.
LIKERT = "satisfaction"
#: The within-subject factor (the interface) and the subject.
CONDITION = "condition"
SUBJECT = "participant_id"
#: The columns that match a trial across conditions within a subject (the Wilcoxon test's pairs).
PAIR_KEYS = ("target_id", "lighting")
#: How the Wilcoxon p is computed (scipy.stats.wilcoxon's ``method``; ``auto``: exact for small samples).
WILCOXON_METHODS = ("auto", "exact", "asymptotic")
WILCOXON_METHOD = "auto"
#: The interface whose editing logs the fine-tuning analysis reads (the manifold editor's).
LOG_CONDITION = "manifold"
#: What renders a missing error (``--renders``) without a stimulus set: geometry, size and spp; and its seed.
RENDER = {"geometry": "sphere", "resolution": 64, "spp": 64}
RENDER_SEED = 0
