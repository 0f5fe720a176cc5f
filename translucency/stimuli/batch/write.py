"""Writing a rendered set: its files (``_write``) and the record of ``provenance.json`` (``_provenance``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ..cache import description_key
from ..io import PREVIEW_EXPOSURE, STIMULUS_COLUMNS, write_stimulus_set
from ..materials import RGB_COLUMNS
from ..scene import DEFAULT_RFILTER
from .request import STIMULUS_EXTRA_COLUMNS, StimulusSetRequest
from .setup import _Setting

__all__: list[str] = []  # private to the batch: the run writes with them


def _write(
    request: StimulusSetRequest, setting: _Setting, ratios: dict[str, float], provenance: dict[str, Any]
) -> None:
    """The set's files (:func:`~.io.write_stimulus_set`): object mask, images, previews, tables, provenance."""
    from ..render import object_mask

    stimuli = setting.stimuli
    mask_rel = "masks/mask.png"
    # A chromatic set's stimuli.csv carries each stimulus's albedo channels (a grey set's is as before).
    chromatic = any(m.is_chromatic for m in request.materials)
    colour_columns = list(RGB_COLUMNS) if chromatic else []
    rows = [
        {
            "stimulus_id": s.stimulus_id,
            "material_id": s.material_id,
            "geometry": setting.geometry.name,
            "lighting": s.lighting,
            "width": request.resolution,
            "height": request.resolution,
            "spp": s.spp,
            "seed": int(request.seed),
            "image": f"{s.stimulus_id}.exr",
            "preview": f"{s.stimulus_id}.png",
            "render_seconds": round(s.seconds, 4),
            "mask": mask_rel,
            "noise_cubic_root": s.noise(),
            "noise_ratio": ratios[s.stimulus_id],
            "render_seed": s.seed,
            **(dict(zip(RGB_COLUMNS, s.material.rgb)) if chromatic else {}),
        }
        for s in stimuli
    ]
    write_stimulus_set(
        setting.out_dir,
        request.materials,
        rows,
        {s.stimulus_id: s.image() for s in stimuli},
        material_ids=request.material_ids,
        masks={mask_rel: object_mask(stimuli[0].scene, variant=setting.variant)},
        columns=list(STIMULUS_COLUMNS) + list(STIMULUS_EXTRA_COLUMNS) + colour_columns,
        hash_images=True,
        provenance=provenance,
    )


def _provenance(request: StimulusSetRequest, setting: _Setting, counts: dict[str, int]) -> dict[str, Any]:
    """The keyword arguments of ``provenance.json`` (:func:`translucency._io.write_provenance`)."""
    geom = setting.geometry
    record = {
        "geometry": {
            "spec": str(request.geometry),
            "name": geom.name,
            "key": geom.key,
            "size": geom.size,
            "thickness_match": setting.thickness,
        },
        "distribution": request.distribution,
        "lightings": {name: rig.key() for name, rig in setting.rigs.items()},
        "resolution": request.resolution,
        "spp": request.spp,
        "sampler": request.sampler,
        "integrator": request.integrator,
        "noise_target": request.noise_target,
        "max_spp": request.max_spp if request.noise_target is not None else None,
        "noise_scale": request.noise_scale,
        "cache": str(setting.cache.root),
        "preview_exposure": PREVIEW_EXPOSURE,
        "scheduler": str(request.scheduler) if request.scheduler is not None else None,
    }
    if request.rfilter != DEFAULT_RFILTER:  # only then: a default set's provenance stays as it was
        record["rfilter"] = request.rfilter
    if request.envmap is not None:
        # the map's path, so that renders compared with these stimuli (the manifold step's) use it
        record["envmap"] = str(Path(request.envmap).resolve())
    record.update(request.config or {})
    inputs = {
        "materials": [m.to_dict() for m in request.materials],
        "ids": list(request.material_ids),
        "geometry": geom.key,
    }
    return {
        "config": record,
        "seeds": {"seed": int(request.seed)},
        "variant": setting.variant,
        "inputs_hash": description_key(inputs),
        "extra": {"summary": counts},
    }
