"""The 2AFC triplet study's defaults and allowed values, in a module that imports nothing.

The library's functions and :class:`~translucency.studies.triplets.design.DesignSpec` take their
defaults from here, and the command-line parser reads them for its help texts and choices without
loading NumPy or pandas (``translucency --help`` stays fast).
"""

__all__ = [
    "ANSWERS_PER_TRIPLET",
    "HIT_SIZE",
    "CONTROLS_PER_HIT",
    "IMAGE_DISPLAY",
    "IMAGE_DISPLAYS",
    "DEFAULT_CONTROL_THRESHOLD",
    "N_BOOT",
    "CONFIDENCE",
    "EMBED_FORMATS",
    "EMBEDDING_METHOD",
    "N_INIT",
    "TEST_FRACTION",
    "LEARNED_L2",
    "LEARNED_NET",
    "SIMULATED_METRIC",
    "SIMULATED_PARTICIPANTS",
    "RANDOM_FRACTION",
    "SLOPE",
    "LAPSE",
    "ANSWER_FORMATS",
    "SAVE_MODES",
]

# The design (DesignSpec): the paper's 5 answers per triplet, HITs of 40 test and 2 control triplets.
ANSWERS_PER_TRIPLET = 5
HIT_SIZE = 40
CONTROLS_PER_HIT = 2
#: How the runner may show a study's images (DesignSpec.image_display; the runner's create_app).
IMAGE_DISPLAYS = ("pixelated", "native")
IMAGE_DISPLAY = IMAGE_DISPLAYS[0]

#: Participants whose control accuracy is below this are discarded (docs/studies.md).
DEFAULT_CONTROL_THRESHOLD = 0.75

# The bootstrap intervals of the accuracies.
N_BOOT = 1000
CONFIDENCE = 0.95

# The human space (study embed) and the learned metric (study learn-metric), which splits as it does.
EMBED_FORMATS = ("study", "lagunas2019")
EMBEDDING_METHOD = "soe"
N_INIT = 4
#: Share of the (material) triplets held out to score the fit (format study).
TEST_FRACTION = 0.2
LEARNED_L2 = 1e-3
LEARNED_NET = "squeeze"

# Simulated observers (study simulate).
SIMULATED_METRIC = "cubic_root"
SIMULATED_PARTICIPANTS = 20
RANDOM_FRACTION = 0.2
SLOPE = 2.0
LAPSE = 0.02
#: Answer.taskAnswers JSON (the first, the default) or flattened Answer.* columns.
ANSWER_FORMATS = ("json", "flat")

#: Where a jsPsych export's data go (the first: the default): the participant's browser downloads them,
#: jatos.js submits them, or a POST.
SAVE_MODES = ("local", "jatos", "url")
