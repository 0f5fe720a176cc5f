"""Analysis: metric accuracy, repeated-measures ANOVA, Wilcoxon, Mantel, Procrustes, agreement statistics."""

__all__: list[str] = []
