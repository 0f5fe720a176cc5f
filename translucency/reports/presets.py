"""The defaults and file names of ``translucency report`` and ``reproduce``, in a module that imports
nothing heavy, so that the command-line parser reads them (its help texts) without loading the pipeline."""

__all__ = [
    "METHODS",
    "SCALES",
    "REPORT_DEFAULTS",
    "PAPER_SCALE",
    "TOOLKIT_PAPER_RESOLUTION",
    "REPRODUCE_DEFAULTS",
    "SUMMARY_NAME",
    "RUNS_NAME",
]

#: ``--method`` values of report and reproduce: the paper's method, the toolkit's, or both on the same renders.
METHODS = ("paper", "toolkit", "both")

#: ``--scale`` of report: the demo's sizes (the default) or the paper's.
SCALES = ("demo", "paper")
#: ``translucency report``'s (and ``demo``'s) sizes: :class:`~translucency.reports.pipeline.PipelineConfig`'s
#: defaults, the demo scale.
REPORT_DEFAULTS = {"materials": 16, "resolution": 64, "spp": 64, "known": 0}
#: The paper's sizes (``--scale paper``): 100 materials at the native 512 x 512 (Sec. 4.3; inverse
#: rendering at 128). The paper gives no spp: 512 is this toolkit's choice, not the paper's.
PAPER_SCALE = {"materials": 100, "resolution": 512, "spp": 512}
#: Stimulus size of ``--scale paper --method toolkit`` (measured: docs/reproduction-history.md).
TOOLKIT_PAPER_RESOLUTION = 128

#: The run's summary in the output folder (kept in the repo as docs/reproduction/paper-count.json).
SUMMARY_NAME = "paper-count.json"
#: Each invocation's start, end and wall seconds.
RUNS_NAME = "reproduce-runs.json"

#: The paper's count (Sec. 4.1, 4.4.1), the toolkit's 128 px stimuli (docs/reproduction-history.md,
#: "Stimulus resolution") and the sample counts chosen by a noise target (the paper gives no spp).
REPRODUCE_DEFAULTS = {
    "method": "toolkit",
    "materials": 100,
    "resolution": 128,
    "grid_size": 12,
    "known": 8,
    # the first 2 of them again from 512 px targets (the paper's second size; 648 s a material in the kept
    # run, docs/reproduction/paper-count.json: its targets and two evaluations are 16 x the pixels)
    "known_hires": 2,
    "hires_resolution": 512,
    # first batch, then more samples until each stimulus's noise ratio is at most the target
    "spp": 32,
    "noise_target": 0.5,
    "max_spp": 256,
    # Figure 3's noise-free judge: two 64-spp halves per render, four fresh seeds per point; its paired t-test
    # detects a difference of 0.11 at 80 % power (measured on 30 Lucy points: docs/inverse-rendering/
    # judge-power-lucy30-2026-12-24.json; 256 spp: 0.078, projected, at twice the judge's time)
    "judge_spp": 128,
    "judge_seeds": 4,
}
