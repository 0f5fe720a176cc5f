"""Image distances: cubic_root, anisoshading, ms_ssim, fovvideovdp, lpips; one registry, pairwise matrices."""

__all__: list[str] = []
