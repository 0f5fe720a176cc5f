"""Lighting rigs ``front``, ``side`` and ``back`` (paper, Section 3.2.1).

Each rig is a strong square area light that acts as a directional source from one direction
relative to the camera, a filling environment map and a ground plane that catches the shadow and
the caustics cast through the object.

Geometry of the rig (scene units; the object is at most 1 unit across, centred at x = z = 0 and
resting on the ground y = 0, Y up):

* The camera sits at :data:`CAMERA_ORIGIN` = (0, 0.6, 3.6) and looks at :data:`CAMERA_TARGET`
  = (0, 0.5, 0) with a 22 degree field of view, i.e. along -z: 1.4 units of the scene span the
  image at the object, which fills about 70% of its height.
* The key light is a square of side :attr:`LightingRig.light_size` (default 4) at
  :attr:`LightingRig.light_distance` (default 20) from the target (it subtends about 11 degrees),
  facing it, in the direction
  given by an azimuth (degrees around +y, 0 = towards the camera, 90 = camera's right) and an
  elevation above the horizon:

  ========  =======  =========  ==========================================================
  rig       azimuth  elevation  note
  ========  =======  =========  ==========================================================
  front     30       35         above and right of the camera, outside its view, so it
                                never stands between the camera and the object
  side      90       20         from the camera's right
  back      180      30         behind the object, above the top of the frame
  ========  =======  =========  ==========================================================

  Its radiance (default 100) gives an irradiance of about 4 at the object (radiance x area /
  distance^2), about four times what the environment adds, so the direction dominates. It is
  far away so that it acts nearly like a directional light on the object.
* The environment map is, by default, a procedural, deterministic lat-long backdrop:
  achromatic, radiance 0.35 at the horizon falling to 0.2 at the zenith, 0.3 below the horizon
  (64 x 32 texels, made in numpy; no file). It is the nearly uniform background of the paper's
  stimuli. ``envmap=PATH`` uses an HDR/EXR lat-long map instead (its hash
  enters the cache key) scaled by ``env_scale``.
* The ground is a diffuse square of side 8 at y = 0 with reflectance 0.5: large enough for the
  side light's shadow (2.7 units long), small enough that the key light's "foot" (the ground
  point below the light, where a finite light is brightest) is off it: an unbounded ground made a
  clipped hot spot behind the object under the back light. Its far edge shows behind the
  object's lower half.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from .._io import file_sha256  # here too: a public name of this module
from ..errors import InputFileError, StimulusError
from .defaults import LIGHTING_NAMES

__all__ = [
    "LIGHTINGS",
    "CAMERA_ORIGIN",
    "CAMERA_TARGET",
    "CAMERA_FOV",
    "LightingRig",
    "get_lighting",
    "procedural_envmap",
    "look_at_matrix",
    "check_envmap_values",
    "file_sha256",
]

CAMERA_ORIGIN = (0.0, 0.6, 3.6)
CAMERA_TARGET = (0.0, 0.5, 0.0)
CAMERA_FOV = 22.0

#: Key-light direction of each rig of :data:`~.defaults.LIGHTING_NAMES` (front, side, back):
#: (azimuth, elevation) in degrees, relative to the camera.
LIGHTINGS = dict(zip(LIGHTING_NAMES, ((30.0, 35.0), (90.0, 20.0), (180.0, 30.0)), strict=True))


@lru_cache(maxsize=4)
def procedural_envmap(
    width: int = 64, height: int = 32, *, horizon: float = 0.35, zenith: float = 0.2, ground: float = 0.3
) -> np.ndarray:
    """The default fill: a smooth achromatic sky over a grey floor, lat-long, ``height x width x 3``.

    Row 0 is the zenith (+y) as Mitsuba's ``envmap`` expects. Deterministic (no randomness); the
    returned array is read-only because it is cached.
    """
    theta = (np.arange(height, dtype=np.float64) + 0.5) / height * math.pi  # 0 at +y
    elevation = math.pi / 2 - theta
    sky = horizon + (zenith - horizon) * np.sin(np.clip(elevation, 0.0, None))
    # A soft transition one texel wide at the horizon avoids a hard edge in reflections.
    blend = np.clip(elevation / (math.pi / height) + 0.5, 0.0, 1.0)
    row = blend * sky + (1.0 - blend) * ground
    image = np.repeat(np.repeat(row[:, None, None], width, axis=1), 3, axis=2).astype(np.float32)
    image.setflags(write=False)
    return image


def look_at_matrix(origin, target, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    """4 x 4 camera-to-world matrix with Mitsuba's ``look_at`` convention: local +z points from
    ``origin`` to ``target``, local +x is ``up x direction``."""
    origin, target, up = (np.asarray(v, dtype=np.float64) for v in (origin, target, up))
    direction = target - origin
    direction /= np.linalg.norm(direction)
    left = np.cross(up, direction)
    left /= np.linalg.norm(left)
    new_up = np.cross(direction, left)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = left, new_up, direction, origin
    return m


def check_envmap_values(pixels: np.ndarray, path: str | os.PathLike) -> None:
    """Refuse an environment map with a NaN, infinite or negative texel (radiance is finite and
    non-negative; Mitsuba builds its sampling distribution from the texels) or with no light at all.

    Raises
    ------
    InputFileError
        The first bad texel, by row and column, and how many there are; or a map of zeros.

    Examples
    --------
    >>> check_envmap_values(np.full((2, 4, 3), 0.5), "sky.exr")
    >>> check_envmap_values(np.full((2, 4, 3), -1.0), "sky.exr")
    Traceback (most recent call last):
    ...
    translucency.errors.InputFileError: environment map sky.exr has 24 negative value(s) (first at row 0, column 0): radiance must be finite and non-negative; fix or clamp the map
    """
    pixels = np.asarray(pixels)
    for what, bad in (("NaN", np.isnan(pixels)), ("infinite", np.isinf(pixels)), ("negative", pixels < 0)):
        if bad.any():
            row, col = (int(i) for i in np.argwhere(bad)[0][:2])
            raise InputFileError(
                f"environment map {path} has {int(bad.sum())} {what} value(s) (first at row {row}, column {col}): "
                "radiance must be finite and non-negative; fix or clamp the map"
            )
    if pixels.size and not pixels.any():
        # Mitsuba normalises its sampling distribution by the map's integral: 0 gives NaN pixels.
        raise InputFileError(f"environment map {path} is black (every value is 0): give a map with some light")


@dataclass(frozen=True)
class LightingRig:
    """One lighting condition: key area light, fill environment and ground plane.

    Parameters
    ----------
    name : str
        ``front``, ``side`` or ``back`` (sets the default direction) or any label when
        ``azimuth``/``elevation`` are given.
    azimuth, elevation : float
        Key-light direction in degrees (0 azimuth = towards the camera, 90 = camera's right);
        elevation in [5, 85].
    light_distance, light_size, light_radiance : float, default 20, 4, 100
        Placement, side length and radiance of the square key light.
    envmap : Path, optional
        Lat-long HDR/EXR environment; None uses :func:`procedural_envmap`.
    env_scale : float, default=1
        Multiplier of the environment's radiance.
    ground_reflectance : float, default=0.5
        Diffuse reflectance of the ground plane, in [0, 1].

    Raises
    ------
    StimulusError
        An unknown name without a direction, or a value out of range.
    InputFileError
        ``envmap`` does not exist, or an EXR one is not a lat-long map or has a NaN, infinite or
        negative value (:func:`check_envmap_values`).
    """

    name: str
    azimuth: float | None = None
    elevation: float | None = None
    light_distance: float = 20.0
    light_size: float = 4.0
    light_radiance: float = 100.0
    envmap: Path | None = None
    env_scale: float = 1.0
    ground_reflectance: float = 0.5
    envmap_hash: str = field(default="", init=False)

    def __post_init__(self) -> None:
        if self.azimuth is None or self.elevation is None:
            if self.name not in LIGHTINGS:
                raise StimulusError(f"unknown lighting {self.name!r}: choose from {', '.join(LIGHTINGS)}")
            az, el = LIGHTINGS[self.name]
            object.__setattr__(self, "azimuth", float(self.azimuth if self.azimuth is not None else az))
            object.__setattr__(self, "elevation", float(self.elevation if self.elevation is not None else el))
        if not 5.0 <= float(self.elevation) <= 85.0:
            raise StimulusError(f"lighting {self.name}: elevation={self.elevation} must be in [5, 85] degrees")
        for attr in ("light_distance", "light_size", "light_radiance", "env_scale"):
            value = float(getattr(self, attr))
            if not (math.isfinite(value) and value > 0):
                raise StimulusError(f"lighting {self.name}: {attr}={value} must be positive")
        if not 0.0 <= self.ground_reflectance <= 1.0:
            raise StimulusError(f"lighting {self.name}: ground_reflectance={self.ground_reflectance} must be in [0, 1]")
        if self.envmap is not None:
            p = Path(self.envmap)
            if not p.is_file():
                raise InputFileError(f"environment map {p} not found (give an .exr or .hdr lat-long file)")
            if p.suffix.lower() not in (".exr", ".hdr", ".rgbe", ".pfm"):
                raise InputFileError(
                    f"environment map {p}: expected an .exr or .hdr file, got {p.suffix or 'no suffix'}"
                )
            if p.suffix.lower() == ".exr":
                from ..images import read_image

                try:  # fail here, with the file's name, rather than inside Mitsuba mid-batch
                    env = read_image(p)
                except InputFileError as exc:
                    raise InputFileError(f"environment map {p} is not a readable EXR: {exc}") from None
                if env.ndim != 3 or env.shape[1] < 2 * env.shape[0] * 0.9:
                    raise InputFileError(
                        f"environment map {p} is {env.shape[1]} x {env.shape[0]}: expected a lat-long map about twice as wide as high"
                    )
                check_envmap_values(env, p)
            object.__setattr__(self, "envmap", p)
            object.__setattr__(self, "envmap_hash", file_sha256(p))
        else:
            object.__setattr__(self, "envmap_hash", "procedural-v1")

    @property
    def light_direction(self) -> np.ndarray:
        """Unit vector from the target towards the key light (world space, camera on +z)."""
        az, el = math.radians(self.azimuth), math.radians(self.elevation)
        return np.array([math.sin(az) * math.cos(el), math.sin(el), math.cos(az) * math.cos(el)])

    @property
    def light_position(self) -> np.ndarray:
        """Centre of the key light."""
        return np.asarray(CAMERA_TARGET) + self.light_distance * self.light_direction

    def key(self) -> dict:
        """Everything that changes the rendered image, for cache keys."""
        return {
            "name": self.name,
            "azimuth": self.azimuth,
            "elevation": self.elevation,
            "light_distance": self.light_distance,
            "light_size": self.light_size,
            "light_radiance": self.light_radiance,
            "env": self.envmap_hash,
            "env_scale": self.env_scale,
            "ground_reflectance": self.ground_reflectance,
        }

    def scene_entries(self) -> dict:
        """Mitsuba scene-dict entries ``key_light``, ``environment`` and ``ground``.

        Transforms are 4 x 4 numpy matrices and the procedural environment a numpy array;
        :func:`translucency.stimuli.render.load_scene` turns them into Mitsuba objects, so that
        this stays pure (no Mitsuba import).
        """
        up = (0.0, 1.0, 0.0) if abs(self.light_direction[1]) < 0.99 else (0.0, 0.0, 1.0)
        half = self.light_size / 2.0
        entries = {
            "key_light": {
                "type": "rectangle",
                # A rectangle faces +z locally; look_at turns +z towards the target.
                "to_world": look_at_matrix(self.light_position, CAMERA_TARGET, up) @ np.diag([half, half, 1.0, 1.0]),
                "emitter": {"type": "area", "radiance": {"type": "rgb", "value": [self.light_radiance] * 3}},
            },
            "ground": {
                "type": "rectangle",
                # The rectangle's normal +z turned to +y; side 8.
                "to_world": np.array([[4.0, 0, 0, 0], [0, 0, 4.0, 0], [0, -4.0, 0, 0], [0, 0, 0, 1]]),
                "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [self.ground_reflectance] * 3}},
            },
        }
        if self.envmap is None:
            entries["environment"] = {"type": "envmap", "bitmap": procedural_envmap(), "scale": self.env_scale}
        else:
            entries["environment"] = {"type": "envmap", "filename": str(self.envmap), "scale": self.env_scale}
        return entries


def get_lighting(name: str, *, envmap: str | os.PathLike | None = None, **options: float) -> LightingRig:
    """The rig ``name`` (``front|side|back``), optionally with an environment-map file.

    Examples
    --------
    >>> rig = get_lighting("back")
    >>> rig.azimuth, rig.elevation
    (180.0, 30.0)
    """
    if name not in LIGHTINGS and ("azimuth" not in options or "elevation" not in options):
        raise StimulusError(f"unknown lighting {name!r}: choose from {', '.join(LIGHTINGS)}")
    return LightingRig(name, envmap=Path(envmap) if envmap is not None else None, **options)
