"""Statistics of a within-subject editing study (paper, Section 5.2).

The paper compares two interfaces: per dependent variable (the perceptual error to the target and
the time to completion) a repeated-measures ANOVA on the interface, Bonferroni-corrected over the
variables, alpha = 0.05; for the 1..7 satisfaction rating the Wilcoxon signed-rank test. These
functions take a tidy trials table (DESIGN.md; read it with
:func:`translucency.studies.trials.read_trials`) and column names, and return DataFrames or a
frozen dataclass. They never print, round, render or write; ``translucency analyze user-study``
(reading the file, rendering missing errors, drawing) is :mod:`translucency.reports.user_study_analysis`.

One module per job; the choices (ANOVA, Greenhouse-Geisser, Bonferroni, Wilcoxon's W and z, the
paper's "Z") are stated in the module docstrings and in ``docs/user-study.md``:

``subjects``
    :func:`select_complete_subjects` (the subjects who did every condition) and
    :func:`subject_condition_means`; the condition-list and Likert checks every test shares.
``anova``
    :func:`repeated_measures_anova` on per-subject means, :func:`greenhouse_geisser_epsilon`,
    :func:`partial_eta_squared`.
``wilcoxon``
    :func:`paired_trials` (trial-level pairs within subject) and :func:`wilcoxon_signed_rank`.
``describe``
    :func:`describe_conditions`.
``analyze``
    :func:`analyze_user_study`, the paper's analysis of one task, and its result
    :class:`UserStudyAnalysis`.
"""

from ..._lazy import lazy_package

# Lazy (``translucency._lazy``): the parser reads .defaults without loading pandas. Public names by module.
__getattr__, __dir__ = lazy_package(
    __name__,
    {
        "analyze": ("UserStudyAnalysis", "analyze_user_study"),
        "subjects": ("subject_condition_means", "select_complete_subjects"),
        "anova": ("repeated_measures_anova", "greenhouse_geisser_epsilon", "partial_eta_squared"),
        "wilcoxon": ("paired_trials", "wilcoxon_signed_rank"),
        "describe": ("describe_conditions",),
    },
)
