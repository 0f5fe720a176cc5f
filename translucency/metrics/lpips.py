"""LPIPS (Zhang et al. 2018) with the ``lpips`` package; the distance is the LPIPS value itself.

HDR preparation: each linear image is display-encoded as the stimulus previews are (scaled by
``2**exposure``, clipped to [0, 1], sRGB-encoded), then mapped to [-1, 1] as LPIPS expects;
a one-channel image is repeated to three channels.

Weights, offline: the linear calibration layers ship inside the ``lpips`` package
(``lpips/weights/v0.1/<net>.pth``). The ImageNet backbone (AlexNet, VGG-16 or SqueezeNet 1.1 from
torchvision) would normally be downloaded; here it never is. It is built untrained
(``pnet_rand=True``) and loaded from, in order: the ``weights`` option (``--lpips-weights PATH``),
the environment variable ``TRANSLUCENCY_LPIPS_WEIGHTS``, or torchvision's file in torch's usual
cache (``$TORCH_HOME/hub/checkpoints/alexnet-owt-7be5be79.pth`` etc.). The file may hold a whole
torchvision model (keys ``features.0.weight`` ...) or only its feature layers (keys ``0.weight`` ...).
A missing file is one MetricError naming the option.

``pairwise`` computes each image's backbone features once: LPIPS is a channel-weighted squared
Euclidean distance between unit-normalised features, averaged over positions and summed over
layers, so the whole matrix follows from one Gram matrix per layer (checked against the library's
forward pass pair by pair in ``tests/metrics/test_lpips.py``).

References
----------
Zhang, Isola, Efros, Shechtman and Wang (2018), "The unreasonable effectiveness of deep features
as a perceptual metric", CVPR.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from .._progress import progress
from ..errors import MetricError
from ._torch import display_encode, require, torch_device
from .base import ImageLike, Images, Masks, Metric, as_image_batch, check_image_pair, symmetrize
from .defaults import LPIPS_NET, WEIGHTS_ENV

__all__ = ["LPIPS_NETS", "WEIGHTS_ENV", "backbone_weights_path", "lpips_distance", "LpipsMetric"]

#: Backbone -> torchvision checkpoint file name (in ``torch.hub.get_dir()/checkpoints``).
LPIPS_NETS = {
    "alex": "alexnet-owt-7be5be79.pth",
    "vgg": "vgg16-397923af.pth",
    "squeeze": "squeezenet1_1-b8a52dc0.pth",
}
#: Images per forward pass.
_CHUNK = 16


def backbone_weights_path(net: str, weights: str | os.PathLike | None = None) -> Path:
    """The backbone weights file LPIPS will load for ``net`` (nothing is downloaded).

    Raises
    ------
    MetricError
        An unknown ``net``, or no file: the message names ``--lpips-weights`` and the places searched.
    """
    if net not in LPIPS_NETS:
        raise MetricError(f"unknown LPIPS backbone {net!r}; choose --lpips-net from {', '.join(LPIPS_NETS)}")
    if weights is not None:
        p = Path(weights)
        if not p.is_file():
            raise MetricError(f"LPIPS backbone weights {p} not found (given by --lpips-weights); pass an existing file")
        return p
    env = os.environ.get(WEIGHTS_ENV)
    if env:
        p = Path(env)
        if not p.is_file():
            raise MetricError(f"LPIPS backbone weights {p} not found (given by ${WEIGHTS_ENV}); fix or unset it")
        return p
    torch = require("torch", "lpips")
    cached = Path(torch.hub.get_dir()) / "checkpoints" / LPIPS_NETS[net]
    if cached.is_file():
        return cached
    raise MetricError(
        f"LPIPS backbone weights for --lpips-net {net} not found and are never downloaded: pass --lpips-weights PATH"
        f" (or set ${WEIGHTS_ENV}), or put {LPIPS_NETS[net]} in {cached.parent}"
    )


def _load_backbone(model: Any, path: Path, net: str) -> None:
    import torch

    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # unpickling errors come in many types
        raise MetricError(f"LPIPS backbone weights {path} cannot be read as a torch state dict ({exc})") from None
    if not isinstance(state, dict):
        raise MetricError(f"LPIPS backbone weights {path} hold a {type(state).__name__}, not a state dict")
    if any(k.startswith("features.") for k in state):  # a whole torchvision model: keep its feature layers
        state = {k[len("features.") :]: v for k, v in state.items() if k.startswith("features.")}
    # lpips splits torchvision's ``features`` into slices whose children keep their original index.
    rename = {}
    for slice_name, slice_module in model.net.named_children():
        for index, _ in slice_module.named_children():
            rename[index] = f"{slice_name}.{index}"
    mapped, unused = {}, []
    for key, value in state.items():
        index, _, rest = key.partition(".")
        if index in rename:
            mapped[f"{rename[index]}.{rest}"] = value
        else:
            unused.append(key)
    expected = set(model.net.state_dict())
    missing = sorted(expected - set(mapped))
    if missing or unused:
        detail = f"missing {missing[0]}" if missing else f"unexpected {unused[0]}"
        raise MetricError(
            f"LPIPS backbone weights {path} do not fit --lpips-net {net} ({len(missing)} missing, {len(unused)}"
            f" unexpected key(s), e.g. {detail}); pass the --lpips-net these weights belong to"
        )
    try:
        model.net.load_state_dict(mapped, strict=True)
    except RuntimeError as exc:
        lines = [line.strip() for line in str(exc).splitlines() if "size mismatch" in line] or ["key mismatch"]
        raise MetricError(
            f"LPIPS backbone weights {path} do not fit --lpips-net {net} ({lines[0][:200]}); pass the matching --lpips-net"
        ) from None


def lpips_distance(
    image_a: ImageLike,
    image_b: ImageLike,
    *,
    net: str = LPIPS_NET,
    weights: str | os.PathLike | None = None,
    exposure: float = 0.0,
    device: str | None = None,
) -> float:
    """LPIPS between two linear images (see the module docstring for encoding and weights).

    Raises
    ------
    MetricError
        Shapes differ, missing weights, torch or lpips missing.
    """
    return LpipsMetric(net=net, weights=weights, exposure=exposure, device=device).distance(image_a, image_b)


class LpipsMetric(Metric):
    """Registry wrapper of LPIPS.

    Parameters
    ----------
    net : {'alex', 'vgg', 'squeeze'}, default='alex'
        Backbone.
    weights : path, optional
        Backbone weights file (else ``$TRANSLUCENCY_LPIPS_WEIGHTS``, else torch's cache).
    exposure : float, default=0.0
        Stops before the display encoding.
    device : str, optional
        Torch device (default ``cpu``).
    """

    name = "lpips"

    def __init__(
        self,
        *,
        net: str = LPIPS_NET,
        weights: str | os.PathLike | None = None,
        exposure: float = 0.0,
        device: str | None = None,
    ) -> None:
        require("torch", self.name)
        lpips = require("lpips", self.name)
        self.net = net
        self.weights_path = backbone_weights_path(net, weights)
        self.exposure = float(exposure)
        self.device = torch_device(device, self.name)
        with warnings.catch_warnings():
            # torchvision's notice about the deprecated ``pretrained`` argument lpips still passes
            warnings.filterwarnings("ignore", category=UserWarning, module=r"torchvision\..*")
            model = lpips.LPIPS(net=net, pretrained=True, pnet_rand=True, verbose=False)
        _load_backbone(model, self.weights_path, net)
        self.model = model.eval().to(self.device)

    def options(self) -> dict[str, Any]:
        return {
            "net": self.net,
            "weights": str(self.weights_path),
            "exposure": self.exposure,
            "device": str(self.device),
        }

    def _encode(self, batch: np.ndarray) -> Any:
        import torch

        if batch.shape[-1] == 1:
            batch = np.repeat(batch, 3, axis=-1)
        elif batch.shape[-1] != 3:
            raise MetricError(f"LPIPS needs 1 or 3 channels, the images have {batch.shape[-1]}")
        return torch.from_numpy(display_encode(batch, self.exposure) * 2.0 - 1.0).to(self.device)

    def distance(self, image_a: ImageLike, image_b: ImageLike, *, mask_a: Any = None, mask_b: Any = None) -> float:
        import torch

        a, b = check_image_pair(image_a, image_b)
        with torch.no_grad():
            value = self.model(self._encode(a[None]), self._encode(b[None]))
        return float(value.flatten()[0].item())

    def features(self, batch: np.ndarray, show_progress: bool | None = False) -> list[Any]:
        """Per layer, the N x C x h x w backbone features of a linear N x H x W x C batch, unit-normalised
        along the channels (float32 tensors on the CPU): what the channel weights weigh."""
        import lpips
        import torch

        layers: list[list[Any]] = []
        starts = range(0, len(batch), _CHUNK)
        with torch.no_grad():
            for start in progress(starts, total=len(starts), desc="lpips features", enabled=show_progress):
                x = self.model.scaling_layer(self._encode(batch[start : start + _CHUNK]))
                outs = self.model.net.forward(x)
                for k in range(self.model.L):
                    feats = lpips.normalize_tensor(outs[k])
                    if start == 0:
                        layers.append([])
                    layers[k].append(feats.cpu())
        return [torch.cat(chunks) for chunks in layers]

    def pairwise(self, images: Images, masks: Masks = None, *, show_progress: bool | None = False) -> np.ndarray:
        import torch

        batch = as_image_batch(images)
        n = len(batch)
        squared = torch.zeros((n, n), dtype=torch.float64)
        with torch.no_grad():
            for k, feats in enumerate(self.features(batch, show_progress)):
                # d_ij += mean_hw sum_c w_c (f_i - f_j)^2 = (s_i + s_j - 2 g_ij) with g = (f w) . f / (h w)
                w = self.model.lins[k].model[-1].weight.detach().cpu().reshape(1, -1, 1, 1).double()
                f = feats.double()
                f = f - f.mean(dim=0, keepdim=True)  # a common shift leaves every difference unchanged
                hw = f.shape[-2] * f.shape[-1]
                gram = (f * w).reshape(n, -1) @ f.reshape(n, -1).T / hw
                diag = torch.diagonal(gram)
                squared += diag[:, None] + diag[None, :] - 2.0 * gram
        return symmetrize(torch.clamp(squared, min=0.0).numpy())
