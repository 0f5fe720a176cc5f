"""The names of the grid's point files: a hash of everything that determines a point's result.

The key format must not change without a reason: an unchanged key is what keeps an existing point
file valid (a run resumes from it, a second run computes nothing). Fields that were removed or
added since the first point files are spelled so that those files keep their names.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict
from dataclasses import fields as dataclass_fields
from typing import Any

import numpy as np

from ...stimuli.lighting import file_sha256
from ..inverse import InverseRecipe, get_recipe

__all__: list[str] = []  # private to the grid: plan_grid names the point files with it


#: Bumped when what a point file holds changes (2: evaluation seeds, eq5/optimizer errors, returned).
_POINT_SCHEME = 2

#: Recipe fields removed since point files were first written, at the values every shipped recipe
#: had: a point key spells them as before, so that existing point files stay valid.
_REMOVED_RECIPE_FIELDS = {"start": "eq5", "patience": 0, "smoothing": 0.7, "min_size": 32}
_REMOVED_LEVEL_FIELDS = {"scale": 1.0, "lightings_per_step": 0}

#: Level fields added later, at the value every level had before them: left out of the key then.
_LATER_LEVEL_FIELDS = {"resolution": 0, "one_sided": False}

#: Acceptance-test fields added later, at the value every test had before them: left out then.
_LATER_ACCEPT_FIELDS = {
    "early_look": 0,
    "early_alpha": 0.0,
    "futility_early": 0,
    "first_look": 0,
    "first_alpha": 0.0,
    "last_look_alpha": 0.0,
}

#: Recipe fields added after point files were first written: at their defaults (what every recipe
#: had before them) they stay out of the key, so that existing point files stay valid.
_LATER_RECIPE_FIELDS = {
    f.name: f.default
    for f in dataclass_fields(InverseRecipe)
    if f.name
    in (
        "polish",
        "polish_evaluations",
        "polish_check",
        "final_check",
        "final_check_spp",
        "search_resolution",
        "accept",
        "polish_check_resolution",
        "polish_check_spp",
        "batched",
    )
}


def _recipe_key(recipe: str | InverseRecipe) -> dict[str, Any]:
    fields = asdict(get_recipe(recipe))
    if fields["accept"] is not None:
        fields["accept"] = {
            k: v
            for k, v in fields["accept"].items()
            if not (k in _LATER_ACCEPT_FIELDS and v == _LATER_ACCEPT_FIELDS[k])
        }
    fields["levels"] = [
        {
            **_REMOVED_LEVEL_FIELDS,
            **{k: v for k, v in level.items() if not (k in _LATER_LEVEL_FIELDS and v == _LATER_LEVEL_FIELDS[k])},
        }
        for level in fields["levels"]
    ]
    fields = {**_REMOVED_RECIPE_FIELDS, **fields}
    return {
        name: value
        for name, value in fields.items()
        if not (name in _LATER_RECIPE_FIELDS and value == _LATER_RECIPE_FIELDS[name])
    }


def _point_key(
    xy: np.ndarray,
    method: str,
    recipe: str | InverseRecipe,
    seed: int,
    stamp: str,
    distribution: str = "beckmann",
    medium_scale: float = 1.0,
    envmap: str | None = None,
) -> str:
    fields = {
        "x": repr(float(xy[0])),
        "y": repr(float(xy[1])),
        "method": method,
        "scheme": _POINT_SCHEME,
        "recipe": _recipe_key(recipe) if method == "invert" else None,
        "seed": seed,
        "stamp": stamp,
    }
    # The distribution and medium scale change every render of a point (both methods' evaluations).
    # Beckmann at scale 1, what every point was rendered with before they were read from the set,
    # keeps the old key (those point files are right); any other scene gets its own.
    if (distribution, float(medium_scale)) != ("beckmann", 1.0):
        fields.update(distribution=distribution, medium_scale=repr(float(medium_scale)))
    if envmap is not None:
        # the map's bytes, not its path: the fill light of every render (the procedural sky: no field)
        fields["envmap"] = file_sha256(envmap)
    payload = json.dumps(fields, sort_keys=True, default=str)
    return hashlib.sha256(payload.encode()).hexdigest()[:20]
