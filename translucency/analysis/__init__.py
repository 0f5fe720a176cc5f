"""Analysis: metric accuracy, repeated-measures ANOVA, Wilcoxon, Mantel, Procrustes, agreement statistics.

Lazy (``translucency._lazy``): ``translucency --help`` and the parsers import none of its modules.
"""

from .._lazy import lazy_package

# Public modules, in load order.
__getattr__, __dir__ = lazy_package(
    __name__, ["mantel", "procrustes", "user_study", "accuracy", "agreement", "matching", "ordinal_embedding"]
)
