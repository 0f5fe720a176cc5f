"""Homogeneous translucent materials and their quasi-random sampling.

A material is a rough dielectric boundary (IOR fixed at 1.5) around a homogeneous, achromatic
medium with a Henyey-Greenstein phase function: ``(roughness, sigma_t, albedo, g)``, the paper's
``pi = [rho, sigma_t, alpha, g]`` (Section 2.1).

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
from dataclasses import asdict, dataclass
from typing import Any, Mapping

import numpy as np

from ..errors import StimulusError

__all__ = [
    "IOR",
    "BOUNDS",
    "Material",
    "MaterialSampler",
    "sample_materials",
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

    Raises
    ------
    StimulusError
        If a value is outside its bounds or not finite; the message names the field and the value.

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

    def __post_init__(self) -> None:
        for name in PARAMETERS:
            value = getattr(self, name)
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise StimulusError(f"material {name}={value!r} is not a number") from None
            if not math.isfinite(value):
                raise StimulusError(f"material {name}={value} is not finite")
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

        Other keys are ignored. ``where`` (e.g. ``"materials.csv row 3"``) starts the one-line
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
            return cls(**{name: mapping[name] for name in PARAMETERS})
        except StimulusError as exc:
            if where is None:
                raise
            raise StimulusError(f"{where}: {exc}") from None

    def to_dict(self) -> dict[str, float]:
        """The four parameters as a plain dict."""
        return asdict(self)

    def as_array(self) -> np.ndarray:
        """``[roughness, sigma_t, albedo, g]`` as float64."""
        return np.array([self.roughness, self.sigma_t, self.albedo, self.g], dtype=np.float64)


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
