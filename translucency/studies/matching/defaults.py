"""The matching studies' defaults and allowed values, in a module that imports nothing.

``evaluate_matching_study`` and ``matching_from_sessions`` take their defaults from here, and the
command-line parser reads them for its help texts and choices without loading NumPy, pandas or the
renderer (``translucency --help`` stays fast).
"""

__all__ = [
    "MATCHING_FORMATS",
    "DOWNSAMPLE",
    "N_BOOT",
    "CONFIDENCE",
    "AXIS",
    "STEPS",
    "GEOMETRY",
    "RESOLUTION",
    "SPP",
]

#: ``--format`` values of ``translucency study evaluate-matching`` (the first: the default).
MATCHING_FORMATS = ("lanza2021", "tidy")
#: Box-average KxK blocks of the linear images before the metric (1: as they are).
DOWNSAMPLE = 1
# The bootstrap over participants.
N_BOOT = 1000
CONFIDENCE = 0.95

# The candidates rendered for an editing study's matching trials (matching_from_sessions).
#: Candidate family: the path from the target to the final match and beyond (or one parameter).
AXIS = "path"
STEPS = 7
GEOMETRY = "sphere"
RESOLUTION = 64
SPP = 64
