"""FovVideoVDP (Mantiuk et al. 2021) with pyfvvdp 1.2.2, for images; distance ``10 - JOD``.

Display model and HDR preparation (both options, documented in ``docs/metrics.md``):

- ``display="standard_hdr_linear"`` (default; pyfvvdp's 30-inch 4K HDR monitor, peak 1500 cd/m^2,
  contrast 10^6:1, 10 lux ambient, viewed from 0.75 m: about 75 pixels per degree). Its EOTF is
  linear, so images are passed in absolute photometric units: the linear image times
  ``2**exposure * white_luminance`` cd/m^2 (default 200 cd/m^2, an office monitor's white: a
  diffuse white of 1.0 shows at 200 cd/m^2, and highlights up to 7.5 times brighter stay below the
  display's peak before pyfvvdp clips them).
- any other display of pyfvvdp's ``display_models.json`` with a display-encoded EOTF (e.g.
  ``standard_4k``, an sRGB monitor with a 200 cd/m^2 peak): images are display-encoded first
  (``2**exposure``, clip to [0, 1], sRGB), and pyfvvdp's display model turns them into luminance.

The metric is run non-foveated (foveal sensitivity everywhere), on luminance (pyfvvdp 1.2 converts
RGB to Y with the sRGB/Rec. 709 primaries). FovVideoVDP is not symmetric (the reference sets the
adaptation luminance and the contrast thresholds), so the distance is ``10 - `` the mean of the JODs
of both orders. No file is downloaded: the display models, colour spaces, calibrated parameters and
the CSF look-up tables ship inside the pyfvvdp package.

``pairwise`` decomposes each image into pyfvvdp's contrast pyramid once (its Gaussian pyramid,
expansion, CSF and masking functions) and runs only the per-pair masking and pooling on batches of
pairs; ``tests/metrics/test_fovvideovdp.py`` checks it against ``fvvdp.predict`` pair by pair.

Licence: pyfvvdp is distributed under the Creative Commons Attribution-NonCommercial 4.0 licence
(CC BY-NC 4.0): non-commercial use only.

References
----------
Mantiuk, Denes, Chapiro, Kaplanyan, Rufo, Bachy, Lian and Patney (2021), "FovVideoVDP: a visible
difference predictor for wide field-of-view video", ACM TOG 40(4).
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np

from .._progress import progress
from ..errors import MetricError
from ._torch import display_encode, require, torch_device
from .base import ImageLike, Images, Masks, Metric, as_image_batch, check_image_pair, symmetrize

__all__ = ["DEFAULT_DISPLAY", "WHITE_LUMINANCE", "display_names", "fovvideovdp_distance", "FovVideoVdpMetric"]

DEFAULT_DISPLAY = "standard_hdr_linear"
#: cd/m^2 that a linear value of 1.0 maps to on a linear-EOTF display.
WHITE_LUMINANCE = 200.0
#: The smallest image side the pyramid needs (two bands).
_MIN_SIDE = 8
#: Test images per batch in ``pairwise``.
_TESTS_PER_BATCH = 64


def display_names() -> list[str]:
    """The display models pyfvvdp ships (``fvvdp_data/display_models.json``)."""
    require("pyfvvdp", "fovvideovdp")
    import json
    from importlib import resources

    with resources.files("pyfvvdp").joinpath("fvvdp_data/display_models.json").open() as fh:
        return list(json.load(fh))


def fovvideovdp_distance(
    image_a: ImageLike,
    image_b: ImageLike,
    *,
    display: str = DEFAULT_DISPLAY,
    white_luminance: float = WHITE_LUMINANCE,
    exposure: float = 0.0,
    device: str | None = None,
) -> float:
    """``10 - JOD`` between two linear images (the mean of both orders; see the module docstring).

    Raises
    ------
    MetricError
        Shapes differ, an image under 8 pixels a side, an unknown display, torch or pyfvvdp missing.
    """
    metric = FovVideoVdpMetric(display=display, white_luminance=white_luminance, exposure=exposure, device=device)
    return metric.distance(image_a, image_b)


class FovVideoVdpMetric(Metric):
    """Registry wrapper of FovVideoVDP.

    Parameters
    ----------
    display : str, default='standard_hdr_linear'
        A pyfvvdp display model (:func:`display_names`).
    white_luminance : float, default=200.0
        cd/m^2 of a linear 1.0 on a linear-EOTF display (ignored for display-encoded ones).
    exposure : float, default=0.0
        Stops applied first.
    device : str, optional
        Torch device (default ``cpu``).
    """

    name = "fovvideovdp"

    def __init__(
        self,
        *,
        display: str = DEFAULT_DISPLAY,
        white_luminance: float = WHITE_LUMINANCE,
        exposure: float = 0.0,
        device: str | None = None,
    ) -> None:
        require("torch", self.name)
        pyfvvdp = require("pyfvvdp", self.name)
        known = display_names()
        if display not in known:
            raise MetricError(f"unknown FovVideoVDP display {display!r}; choose one of {', '.join(known)}")
        if not (white_luminance > 0 and math.isfinite(white_luminance)):
            raise MetricError(f"white_luminance must be a positive number of cd/m^2, got {white_luminance!r}")
        self.display = display
        self.white_luminance = float(white_luminance)
        self.exposure = float(exposure)
        self.device = torch_device(device, self.name)
        with warnings.catch_warnings():
            # pyfvvdp's CSF table loader uses a SciPy namespace deprecated since SciPy 1.8
            warnings.filterwarnings("ignore", category=DeprecationWarning)
            self.vdp = pyfvvdp.fvvdp(display_name=display, foveated=False, heatmap=None, quiet=True, device=self.device)
        if (
            self.vdp.local_adapt != "gpyr"
            or self.vdp.contrast != "weber"
            or self.vdp.masking_model != "min_mutual_masking_perc_norm2"
        ):
            raise MetricError(
                f"pyfvvdp {self.vdp.version} uses a configuration this wrapper does not batch"
                f" (local_adapt={self.vdp.local_adapt}, contrast={self.vdp.contrast}); install pyfvvdp 1.2.x"
            )
        self.linear_display = getattr(self.vdp.display_photometry, "EOTF", None) == "linear"

    def options(self) -> dict[str, Any]:
        return {
            "display": self.display,
            "white_luminance": self.white_luminance,
            "exposure": self.exposure,
            "device": str(self.device),
        }

    def _pixels(self, batch: np.ndarray) -> Any:
        """What pyfvvdp's display model takes: cd/m^2 (linear EOTF) or display-encoded [0, 1]; N x C x H x W."""
        import torch

        if batch.shape[-1] not in (1, 3):
            raise MetricError(f"FovVideoVDP needs 1 or 3 channels, the images have {batch.shape[-1]}")
        if min(batch.shape[1:3]) < _MIN_SIDE:
            raise MetricError(f"FovVideoVDP needs images of at least {_MIN_SIDE} pixels a side, got {batch.shape[1:3]}")
        if self.linear_display:
            scaled = np.asarray(batch, dtype=np.float32) * np.float32(2.0**self.exposure * self.white_luminance)
            pixels = np.ascontiguousarray(np.moveaxis(scaled, -1, 1))
        else:
            pixels = display_encode(batch, self.exposure)
        return torch.from_numpy(pixels.astype(np.float32))

    def _luminance(self, batch: np.ndarray) -> Any:
        """Absolute luminance N x 1 x H x W through pyfvvdp's own display model and RGB -> Y."""
        from pyfvvdp.video_source import fvvdp_video_source_array

        pixels = self._pixels(batch)[:, :, None]  # B C F H W
        source = fvvdp_video_source_array(
            pixels,
            pixels,
            0,
            dim_order="BCFHW",
            display_photometry=self.vdp.display_photometry,
            color_space_name=self.vdp.color_space,
        )
        return source.get_test_frame(0, device=self.device)[:, :, 0]

    def _jod(self, test: np.ndarray, reference: np.ndarray) -> float:
        import torch

        t, r = self._pixels(test[None])[0], self._pixels(reference[None])[0]
        with torch.no_grad():
            q, _ = self.vdp.predict(t, r, dim_order="CHW")
        return float(q)

    def distance(self, image_a: ImageLike, image_b: ImageLike, *, mask_a: Any = None, mask_b: Any = None) -> float:
        a, b = check_image_pair(image_a, image_b)
        if np.array_equal(a, b):
            return 0.0
        return float(10.0 - 0.5 * (self._jod(a, b) + self._jod(b, a)))

    def jod_matrix(self, images: Images, *, show_progress: bool | None = False) -> np.ndarray:
        """``JOD[i, j]``: image ``i`` as the test against image ``j`` as the reference (10 on the diagonal)."""
        import torch
        from pyfvvdp.fvvdp_lpyr_dec import fvvdp_contrast_pyr

        batch = as_image_batch(images)
        n, height, width = batch.shape[:3]
        vdp = self.vdp
        with torch.no_grad():
            lum = self._luminance(batch)
            pyr = fvvdp_contrast_pyr(width, height, vdp.pix_per_deg, self.device)
            n_bands = pyr.get_band_count() - 1
            if n_bands < 1:
                raise MetricError(f"FovVideoVDP has no frequency band for {height} x {width} images; use larger images")
            # pyfvvdp's contrast pyramid (fvvdp_contrast_pyr.decompose), per image: Laplacian layer
            # and the expanded coarser Gaussian level, the local background of a reference.
            gauss = pyr.gaussian_pyramid_dec(lum, pyr.height + 1, 0.4)
            layers, backgrounds, thresholds = [], [], []
            rho_band = pyr.get_freqs()
            for bb in range(n_bands):
                expanded = pyr.gausspyr_expand(gauss[bb + 1], [gauss[bb].shape[-2], gauss[bb].shape[-1]], 0.4)
                layers.append(gauss[bb] - expanded)
                background = torch.clamp(expanded, min=0.1)
                backgrounds.append(background)
                # contrast thresholds 1/S from the reference's background (non-foveated: ecc 0, res_mag 1)
                # (pyfvvdp's interp3 wants every query shaped alike)
                rho = torch.full_like(background, float(rho_band[bb]))
                ecc = torch.zeros_like(background)
                sensitivity = vdp.cached_sensitivity(rho, vdp.omega[0], background, ecc, vdp.csf_sigma)
                thresholds.append(torch.reciprocal(sensitivity * 10.0 ** (vdp.sensitivity_correction / 20.0)))
            band_mul = [1.0 if bb == 0 else 2.0 for bb in range(n_bands)]  # pyr.get_band (never the base band here)
            beta_jod = 10.0**vdp.log_jod_exp
            jod = np.full((n, n), 10.0)
            for j in progress(range(n), total=n, desc="fovvideovdp references", enabled=show_progress):
                for start in range(0, n, _TESTS_PER_BATCH):
                    tests = slice(start, min(start + _TESTS_PER_BATCH, n))
                    quality = 0.0
                    for bb in range(n_bands):
                        bkg = backgrounds[bb][j : j + 1]
                        t_f = torch.clamp(layers[bb][tests] / bkg, max=1000.0) * band_mul[bb]
                        r_f = torch.clamp(layers[bb][j : j + 1] / bkg, max=1000.0) * band_mul[bb]
                        d = vdp.apply_masking_model(t_f, r_f.expand_as(t_f), thresholds[bb][j : j + 1], 0)
                        # per band: the normalised beta-norm over pixels; over bands: the sum (beta_sch = 1)
                        quality = quality + vdp.lp_norm(d.flatten(1), vdp.beta, dim=1, normalize=True)[:, 0]
                    q = torch.abs(quality).double()
                    values = math.copysign(1.0, vdp.jod_a) * (abs(vdp.jod_a) ** (1.0 / beta_jod) * q) ** beta_jod + 10.0
                    jod[tests, j] = values.cpu().numpy()
            np.fill_diagonal(jod, 10.0)
        return jod

    def pairwise(self, images: Images, masks: Masks = None, *, show_progress: bool | None = False) -> np.ndarray:
        jod = self.jod_matrix(images, show_progress=show_progress)
        return symmetrize(10.0 - 0.5 * (jod + jod.T))
