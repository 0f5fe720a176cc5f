"""The manifold commands' defaults and allowed values, in a module that imports nothing.

``build_manifold``, the Mantel comparisons and the Eq. 5 blend take their defaults from here, and
the command-line parser reads them for its help texts and choices without loading NumPy, pandas or
scikit-learn (``translucency --help`` stays fast).
"""

__all__ = [
    "DISTANCE_METRIC",
    "N_NEIGHBORS",
    "BLENDS",
    "DEFAULT_BLEND",
    "MANTEL_PERMUTATIONS",
    "GRID_METHODS",
    "GRID_METHOD",
    "INVERSE_SEED",
]

#: The metric of a manifold's distance matrix (the paper's cubic root distance).
DISTANCE_METRIC = "cubic_root"
#: Isomap neighbours (the paper's).
N_NEIGHBORS = 5
#: Eq. 5 blends: ``linear`` (the paper's formula) and ``log`` (sigma_t geometrically; the toolkit's).
BLENDS = ("linear", "log")
DEFAULT_BLEND = "log"
#: Permutations of the Mantel tests between two manifolds, or a manifold and the human space.
MANTEL_PERMUTATIONS = 999
#: What ``manifold grid --method`` computes at each point: Eq. 5 (``interp``), Eq. 4 (``invert``) or both.
GRID_METHODS = {"both": ("interp", "invert"), "interp": ("interp",), "invert": ("invert",)}
GRID_METHOD = "both"
#: Base seed of a grid point's or one point's inverse renders (each render's seed is hashed from it).
INVERSE_SEED = 0
