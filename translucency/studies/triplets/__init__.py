"""The paper's 2AFC triplet study: its design (:mod:`.design`), MTurk and jsPsych export and import
(:mod:`.mturk`, :mod:`.importer`, :mod:`.jspsych`, :mod:`.jspsych_import`), participant
filtering (:mod:`.filtering`), simulated observers (:mod:`.simulate`), the metrics' raw and
majority accuracy (:mod:`.evaluate`), the self-hosted runner (:mod:`.runner` over
:mod:`.runner_sessions`), the Psych-DS export (:mod:`.psychds`), the Lagunas et al. 2019 votes
(:mod:`.lagunas_votes`), and beyond the paper the human space (:mod:`.embedding`) and the learned
metric (:mod:`.learned_metric`) fitted to the answers. Import the modules themselves (or the names
from ``translucency.studies``); this package's ``__init__`` loads nothing.
"""
