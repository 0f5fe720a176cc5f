"""The metrics' defaults, in a module that imports nothing: the torch metrics take them from here,
and the command-line parser reads them for its help texts without loading torch."""

__all__ = ["LPIPS_NET", "DEVICE", "WEIGHTS_ENV"]

#: LPIPS's backbone (the lpips package's default, the LPIPS paper's best-calibrated).
LPIPS_NET = "alex"
#: The torch device of ms_ssim, fovvideovdp, lpips and learned.
DEVICE = "cpu"
#: Environment variable naming a backbone weights file.
WEIGHTS_ENV = "TRANSLUCENCY_LPIPS_WEIGHTS"
