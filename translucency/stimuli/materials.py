"""Homogeneous translucent materials and their quasi-random sampling.

A material is a rough dielectric boundary (IOR fixed at 1.5) around a homogeneous, achromatic
medium with a Henyey-Greenstein phase function: ``(roughness, sigma_t, albedo, g)``, the paper's
``pi = [rho, sigma_t, alpha, g]`` (Section 2.1).

Beyond the paper (issue 16, docs/chromatic.md): a material may carry a per-channel albedo
``albedo_rgb`` (linear sRGB / Rec. 709 primaries, each in [0, 1]) with the same extinction in every
channel. Its ``albedo`` is then the luminance of ``albedo_rgb``
(:data:`LUMINANCE_WEIGHTS`: Y = 0.2126 R + 0.7152 G + 0.0722 B), so that every achromatic code
path (the manifold, Eq. 5, metrics on luminance) keeps meaning "how much light survives". A grey
material (``albedo_rgb=None``; an RGB-equal ``albedo_rgb`` normalises to it) has the same
``to_dict()``, CSV rows, scene dict and render-cache keys as before colour existed.

Sampling (paper, Section 3.2.1) draws a scrambled Halton sequence in four dimensions and warps it:

* ``albedo = xi_a ** 5`` with ``xi_a`` uniform on [0, 1], which skews albedo towards low values;
* ``sigma_t = xi_s ** -5`` with ``xi_s`` uniform on ``[10000 ** (-1/5), 0.01 ** (-1/5)]``
  = [0.158, 2.512], so that sigma_t spans exactly 0.01..10000 and is skewed towards low extinction;
* roughness uniform on [0.01, 0.6] and g uniform on [-0.99, 0.99].

We read the paper's "xi a random number" for sigma_t as a uniform variable on the interval that maps
onto the stated bounds (the paper gives the exponent and the bounds, not the interval). g = +-1 is a
delta phase function, so the default g range stops at +-0.99. Every exponent and range is a field of
:class:`MaterialSampler`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from .._io import finite_number
from ..errors import StimulusError
from ..images import LUMINANCE_WEIGHTS
from .colour import albedo_from_hue_chroma

__all__ = [
    "IOR",
    "BOUNDS",
    "Material",
    "MaterialSampler",
    "sample_materials",
    "CHROMA_RANGE",
    "sample_chromatic_materials",
    "hue_variants",
    "LUMINANCE_WEIGHTS",
    "RGB_COLUMNS",
    "luminance",
]

#: Index of refraction of the dielectric boundary (paper, Section 3.2.1).
IOR = 1.5

#: Closed bounds of each parameter; g is open at +-1.
BOUNDS = {
    "roughness": (0.01, 0.6),
    "sigma_t": (0.01, 10000.0),
    "albedo": (0.0, 1.0),
    "g": (-1.0, 1.0),
}

PARAMETERS = ("roughness", "sigma_t", "albedo", "g")

#: Optional columns of materials.csv and stimuli.csv (and keys of ``to_dict``) of a chromatic albedo.
RGB_COLUMNS = ("albedo_r", "albedo_g", "albedo_b")
#: How far a given ``albedo`` may be from the luminance of ``albedo_rgb`` (a hand-written CSV
#: rounds); within it, ``albedo`` is replaced by the exact luminance.
LUMINANCE_TOLERANCE = 1e-3


def luminance(rgb: Any) -> Any:
    """Y of linear Rec. 709 RGB (the last axis): ``0.2126 R + 0.7152 G + 0.0722 B``.

    >>> round(luminance((1.0, 1.0, 1.0)), 12)
    1.0
    """
    rgb = np.asarray(rgb, dtype=np.float64)
    y = rgb @ np.asarray(LUMINANCE_WEIGHTS)
    return float(y) if y.ndim == 0 else y


@dataclass(frozen=True)
class Material:
    """Optical parameters of one homogeneous translucent material.

    Parameters
    ----------
    roughness : float
        GGX alpha of the rough dielectric boundary, in [0.01, 0.6].
    sigma_t : float
        Extinction coefficient in inverse scene units, in [0.01, 10000].
    albedo : float
        Single-scattering albedo, in [0, 1].
    g : float
        Henyey-Greenstein asymmetry, in (-1, 1).
    albedo_rgb : tuple of 3 float, optional
        Per-channel single-scattering albedo (linear Rec. 709 RGB, each in [0, 1]); ``albedo`` must
        then be its luminance (within :data:`LUMINANCE_TOLERANCE`; it is set to the exact value).
        An RGB-equal value normalises to None (grey). :meth:`chromatic` computes ``albedo``.

    Raises
    ------
    StimulusError
        If a value is outside its bounds or not finite, or ``albedo`` is not the luminance of
        ``albedo_rgb``; the message names the field and the value.

    Examples
    --------
    >>> m = Material(roughness=0.1, sigma_t=10.0, albedo=0.9, g=0.5)
    >>> round(m.sigma_t_reduced, 3), round(m.albedo_reduced, 4)
    (5.5, 0.8182)
    """

    roughness: float
    sigma_t: float
    albedo: float
    g: float
    albedo_rgb: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        self._check_parameters()
        if self.albedo_rgb is not None:
            self._check_albedo_rgb()

    @classmethod
    def chromatic(cls, roughness: float, sigma_t: float, rgb: Any, g: float) -> "Material":
        """The material with per-channel albedo ``rgb`` (linear) and ``albedo`` its luminance.

        >>> m = Material.chromatic(0.1, 10.0, (0.8, 0.4, 0.2), 0.0)
        >>> round(m.albedo, 4), m.is_chromatic
        (0.4706, True)
        >>> Material.chromatic(0.1, 10.0, (0.5, 0.5, 0.5), 0.0) == Material(0.1, 10.0, 0.5, 0.0)
        True
        """
        values = _rgb_tuple(rgb)
        return cls(roughness, sigma_t, min(1.0, max(0.0, luminance(values))), g, albedo_rgb=values)

    def _check_albedo_rgb(self) -> None:
        values = _rgb_tuple(self.albedo_rgb)
        if values[0] == values[1] == values[2]:  # grey: the achromatic material, key and scene alike
            if abs(values[0] - self.albedo) > LUMINANCE_TOLERANCE:
                raise StimulusError(f"material albedo={self.albedo} is not the grey albedo_rgb={values}")
            object.__setattr__(self, "albedo", values[0])
            object.__setattr__(self, "albedo_rgb", None)
            return
        y = min(1.0, max(0.0, luminance(values)))
        if abs(y - self.albedo) > LUMINANCE_TOLERANCE:
            raise StimulusError(
                f"material albedo={self.albedo} is not the luminance {y:.6g} of albedo_rgb={values} "
                "(0.2126 R + 0.7152 G + 0.0722 B): give albedo as that, or use Material.chromatic"
            )
        object.__setattr__(self, "albedo", y)
        object.__setattr__(self, "albedo_rgb", values)

    @property
    def is_chromatic(self) -> bool:
        """Whether the albedo differs across channels."""
        return self.albedo_rgb is not None

    @property
    def rgb(self) -> tuple[float, float, float]:
        """The per-channel albedo (``(albedo,) * 3`` for a grey material)."""
        return self.albedo_rgb if self.albedo_rgb is not None else (self.albedo,) * 3

    def _check_parameters(self) -> None:
        for name in PARAMETERS:
            value = getattr(self, name)
            if isinstance(value, (bool, np.bool_)):  # float(True) is 1.0: a CSV's "True" is no parameter value
                raise StimulusError(f"material {name}={value!r} is not a number")
            value = finite_number(f"material {name}", value, error=StimulusError, parse_text=True)
            lo, hi = BOUNDS[name]
            if name == "g":
                if not (lo < value < hi):
                    raise StimulusError(f"material g={value} is out of range: |g| must be < 1")
            elif not (lo <= value <= hi):
                raise StimulusError(f"material {name}={value} is out of range [{lo}, {hi}]")
            object.__setattr__(self, name, value)

    @property
    def ior(self) -> float:
        """Index of refraction (fixed)."""
        return IOR

    @property
    def sigma_s_reduced(self) -> float:
        """Reduced scattering coefficient sigma_s' = albedo * sigma_t * (1 - g)."""
        return self.albedo * self.sigma_t * (1.0 - self.g)

    @property
    def sigma_t_reduced(self) -> float:
        """Reduced extinction sigma_t* = sigma_t * (1 - albedo * g) (first-order similarity)."""
        return self.sigma_t * (1.0 - self.albedo * self.g)

    @property
    def albedo_reduced(self) -> float:
        """Reduced albedo alpha* = sigma_s' / sigma_t*."""
        denom = self.sigma_t_reduced
        return self.sigma_s_reduced / denom if denom > 0 else 0.0

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, Any], *, where: str | None = None) -> "Material":
        """The material of a mapping with the four :data:`PARAMETERS` (a table row, a JSON object).

        ``albedo_r, albedo_g, albedo_b`` (:data:`RGB_COLUMNS`), when all three are there and not
        empty (NaN), give ``albedo_rgb``; ``albedo`` must then be their luminance. Other keys are
        ignored. ``where`` (e.g. ``"materials.csv row 3"``) starts the one-line
        error, so that it names the file or record the values came from.

        Raises
        ------
        StimulusError
            A parameter is missing, not a number or out of range: ``"{where}: material ..."``.
        """
        missing = [name for name in PARAMETERS if name not in mapping]
        try:
            if missing:
                raise StimulusError(f"material has no {', '.join(missing)} (it needs {', '.join(PARAMETERS)})")
            values = {name: mapping[name] for name in PARAMETERS}
            given = [mapping.get(c) for c in RGB_COLUMNS]
            present = [
                v is not None and not (isinstance(v, float) and math.isnan(v)) and str(v).strip() != "" for v in given
            ]
            if any(present) and not all(present):
                raise StimulusError(f"material gives only some of {', '.join(RGB_COLUMNS)}: give all three or none")
            if all(present):
                values["albedo_rgb"] = tuple(given)
            return cls(**values)
        except StimulusError as exc:
            if where is None:
                raise
            raise StimulusError(f"{where}: {exc}") from None

    def to_dict(self) -> dict[str, float]:
        """The four parameters as a plain dict, then ``albedo_r, albedo_g, albedo_b`` if chromatic.

        A grey material's dict is the four parameters only (its cache keys stay as they were).
        """
        out = {name: getattr(self, name) for name in PARAMETERS}
        if self.albedo_rgb is not None:
            out.update(zip(RGB_COLUMNS, self.albedo_rgb))
        return out

    def as_array(self) -> np.ndarray:
        """``[roughness, sigma_t, albedo, g]`` as float64."""
        return np.array([self.roughness, self.sigma_t, self.albedo, self.g], dtype=np.float64)


def _rgb_tuple(rgb: Any) -> tuple[float, float, float]:
    """Three finite floats in [0, 1] (a linear RGB albedo), or a StimulusError naming the value."""
    try:
        if any(isinstance(v, (bool, np.bool_)) for v in rgb):
            raise ValueError("a truth value")
        values = tuple(float(v) for v in rgb)
    except (TypeError, ValueError):
        raise StimulusError(f"material albedo_rgb={rgb!r} is not three numbers") from None
    if len(values) != 3:
        raise StimulusError(f"material albedo_rgb={rgb!r} must have 3 channels (linear R, G, B)")
    for name, v in zip(RGB_COLUMNS, values):
        if not math.isfinite(v) or not 0.0 <= v <= 1.0:
            raise StimulusError(f"material {name}={v} is out of range [0, 1]")
    return values


@dataclass(frozen=True)
class MaterialSampler:
    """Warped, scrambled Halton sampling of the material space (paper, Section 3.2.1).

    Parameters
    ----------
    seed : int, default=0
        Seed of the Halton scrambling (``scipy.stats.qmc.Halton``); the same seed gives the same set.
    albedo_exponent : float, default=5
        ``albedo = xi ** albedo_exponent`` with xi uniform on [0, 1].
    sigma_t_exponent : float, default=5
        ``sigma_t = xi ** -sigma_t_exponent`` with xi uniform on the interval that maps onto
        ``sigma_t_range``.
    sigma_t_range, roughness_range, g_range : tuple of float
        Ranges of the warped variables; roughness and g are uniform over theirs.
    scramble : bool, default=True
        Owen-scramble the sequence (an unscrambled Halton sequence starts at the corner 0).

    Examples
    --------
    >>> mats = MaterialSampler(seed=1).sample(4)
    >>> len(mats), all(0.01 <= m.sigma_t <= 10000 for m in mats)
    (4, True)
    """

    seed: int = 0
    albedo_exponent: float = 5.0
    sigma_t_exponent: float = 5.0
    sigma_t_range: tuple[float, float] = (0.01, 10000.0)
    roughness_range: tuple[float, float] = (0.01, 0.6)
    g_range: tuple[float, float] = (-0.99, 0.99)
    scramble: bool = True

    def __post_init__(self) -> None:
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise StimulusError(f"seed={self.seed!r} must be a non-negative integer (e.g. --seed 0)")
        if self.albedo_exponent <= 0 or self.sigma_t_exponent <= 0:
            raise StimulusError("sampler exponents must be positive")
        for name, (lo, hi), (blo, bhi) in (
            ("sigma_t_range", self.sigma_t_range, BOUNDS["sigma_t"]),
            ("roughness_range", self.roughness_range, BOUNDS["roughness"]),
        ):
            if not (blo <= lo < hi <= bhi):
                raise StimulusError(f"sampler {name}={(lo, hi)} must be increasing and inside [{blo}, {bhi}]")
        lo, hi = self.g_range
        if not (-1 < lo < hi < 1):
            raise StimulusError(f"sampler g_range={(lo, hi)} must be increasing and inside (-1, 1)")

    def unit_points(self, n: int) -> np.ndarray:
        """The first ``n`` points of the (scrambled) Halton sequence in [0, 1)^4."""
        from scipy.stats import qmc

        if n < 1:
            raise StimulusError(f"material count must be at least 1, got {n}")
        return qmc.Halton(d=4, scramble=self.scramble, seed=self.seed).random(n)

    def warp(self, u: np.ndarray) -> np.ndarray:
        """Map unit points (columns: roughness, sigma_t, albedo, g) to parameter values."""
        u = np.asarray(u, dtype=np.float64)
        r_lo, r_hi = self.roughness_range
        g_lo, g_hi = self.g_range
        s_lo, s_hi = self.sigma_t_range
        k = self.sigma_t_exponent
        # sigma_t = xi^-k is decreasing in xi: xi_lo maps to s_hi, xi_hi to s_lo.
        xi_lo, xi_hi = s_hi ** (-1.0 / k), s_lo ** (-1.0 / k)
        xi = xi_lo + u[:, 1] * (xi_hi - xi_lo)
        out = np.empty_like(u)
        out[:, 0] = r_lo + u[:, 0] * (r_hi - r_lo)
        out[:, 1] = np.clip(xi ** (-k), s_lo, s_hi)
        out[:, 2] = u[:, 2] ** self.albedo_exponent
        out[:, 3] = g_lo + u[:, 3] * (g_hi - g_lo)
        return out

    def sample(self, n: int) -> list[Material]:
        """``n`` materials."""
        values = self.warp(self.unit_points(n))
        return [Material(*map(float, row)) for row in values]


def sample_materials(n: int, *, seed: int = 0, **sampler_options: float) -> list[Material]:
    """Shortcut for ``MaterialSampler(seed=seed, **sampler_options).sample(n)``."""
    return MaterialSampler(seed=seed, **sampler_options).sample(n)


#: OKLab chroma range of :func:`sample_chromatic_materials` (uniform): 0 (grey) to 0.15, a clearly
#: coloured albedo that the sRGB gamut holds at every hue for luminances of about 0.2 to 0.7; outside
#: that the chroma is reduced to fit (and reported).
CHROMA_RANGE = (0.0, 0.15)


def _check_chroma_range(chroma_range: tuple[float, float]) -> tuple[float, float]:
    lo, hi = (float(v) for v in chroma_range)
    if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo <= hi):
        raise StimulusError(f"chroma_range={chroma_range!r} must be increasing and non-negative (OKLab chroma)")
    return lo, hi


def sample_chromatic_materials(
    n: int, *, seed: int = 0, chroma_range: tuple[float, float] = CHROMA_RANGE, **sampler_options: Any
) -> tuple[list[Material], list[bool]]:
    """``n`` chromatic materials: the warped Halton of :class:`MaterialSampler` in six dimensions.

    The first four dimensions are warped as :meth:`MaterialSampler.warp` warps them (the grey albedo
    becomes the luminance of the colour); the fifth is the OKLab hue, uniform on [0, 360) degrees,
    the sixth the OKLab chroma, uniform on ``chroma_range`` (default :data:`CHROMA_RANGE`). The
    per-channel albedo is :func:`~.colour.albedo_from_hue_chroma` of them (the same extinction in
    every channel). A six-dimensional Halton sequence is not the four-dimensional one with two
    columns added, so the parameters differ from :func:`sample_materials` at the same seed.

    Returns
    -------
    materials : list of Material
    clipped : list of bool
        Per material: the chroma asked for was outside the sRGB gamut at that hue and luminance and
        was reduced to fit (always reported, never silent).

    Examples
    --------
    >>> mats, clipped = sample_chromatic_materials(4, seed=1)
    >>> len(mats), len(clipped), all(0 <= v <= 1 for m in mats for v in m.rgb)
    (4, 4, True)
    """
    from scipy.stats import qmc

    sampler = MaterialSampler(seed=seed, **sampler_options)
    lo, hi = _check_chroma_range(chroma_range)
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise StimulusError(f"material count must be at least 1, got {n!r}")
    u = qmc.Halton(d=6, scramble=sampler.scramble, seed=sampler.seed).random(int(n))
    values = sampler.warp(u[:, :4])
    hues = 360.0 * u[:, 4]
    chromas = lo + u[:, 5] * (hi - lo)
    materials, clipped = [], []
    for (roughness, sigma_t, albedo, g), hue, chroma in zip(values, hues, chromas):
        rgb, was_clipped = albedo_from_hue_chroma(float(albedo), float(hue), float(chroma))
        materials.append(Material.chromatic(float(roughness), float(sigma_t), rgb, float(g)))
        clipped.append(was_clipped)
    return materials, clipped


def hue_variants(material: Material, hues: Any, chroma: float) -> tuple[list[Material], list[bool]]:
    """``material`` in each OKLab hue of ``hues`` at ``chroma``, every one at its albedo's luminance.

    The colour set of docs/chromatic.md: equal luminance of albedo, so each variant's achromatic
    twin is ``material`` itself. Returns the materials and, per hue, whether the chroma was reduced
    to fit the gamut.
    """
    materials, clipped = [], []
    for hue in hues:
        rgb, was_clipped = albedo_from_hue_chroma(material.albedo, float(hue), chroma)
        materials.append(Material.chromatic(material.roughness, material.sigma_t, rgb, material.g))
        clipped.append(was_clipped)
    return materials, clipped
