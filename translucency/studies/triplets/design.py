"""The 2AFC design: every triplet, control trials, and packing into HITs.

For each lighting, every triplet of a reference material and two *different* other materials is
shown once per participant-assignment: ``M * C(M-1, 2)`` triplets per lighting (1,680 for M = 16,
5,040 over the paper's three lightings; Section 3.2.2). Which candidate goes left (``a``) or right
(``b``) is drawn once per triplet from the seed.

HIT packing: the shuffled triplets are split into HITs of (about) ``hit_size`` triplets; each HIT
also gets ``controls_per_hit`` control trials (one candidate *is* the reference image, so the
expected answer is known) at random positions. Every HIT is then given to ``answers_per_triplet``
different participants (MTurk's ``MaxAssignments``; the runner hands each HIT to that many
participants), so every triplet is answered by at least that many people. Mixing lightings within
a HIT keeps a participant from adapting to one lighting.

The chromatic design (beyond the paper; docs/chromatic.md) pits a hue change against a translucency
change: every triplet is a reference (material m in hue h), the same translucency in another hue
(m, h') and another translucency in the same hue (m', h). A material's *translucency* is its four
parameters (``roughness, sigma_t, albedo, g``, the albedo being the luminance of the colour) and its
*hue* the OKLab hue of its per-channel albedo (``albedo_r, albedo_g, albedo_b`` in materials.csv),
as a set of :func:`translucency.stimuli.materials.hue_variants` has them. The fraction of answers
that pick the same-translucency candidate says how little hue moves perceived translucency (1:
hue never wins; 0.5: a hue change weighs as much as that translucency change). The design table
has the usual columns, so simulate, import and accuracy work on it unchanged; the study's
``stimuli.csv`` adds each stimulus's ``translucency`` (group id) and ``hue`` (degrees) so an
analysis can tell the candidates apart.

References
----------
Section 3.2 of "Navigating the manifold of translucent appearance" (the paper in /work/shared/paper).
"""

from __future__ import annotations

import math
import os
from dataclasses import asdict, dataclass
from itertools import combinations
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import pandas as pd

from ..._io import atomic_write_bytes, ensure_writable_dir, hash_files, write_provenance
from ...errors import StudyError
from ...stimuli.colour import oklch_of
from ...stimuli.materials import PARAMETERS, RGB_COLUMNS
from ..io import DESIGN_COLUMNS, write_design
from .defaults import ANSWERS_PER_TRIPLET, CONTROLS_PER_HIT, HIT_SIZE, IMAGE_DISPLAY, IMAGE_DISPLAYS

__all__ = [
    "DesignSpec",
    "IMAGE_DISPLAYS",
    "HUE_TOLERANCE",
    "all_triplets",
    "chromatic_groups",
    "chromatic_triplets",
    "make_design",
    "select_stimuli",
    "create_study",
]


@dataclass(frozen=True)
class DesignSpec:
    """Parameters of a 2AFC design.

    Parameters
    ----------
    answers_per_triplet : int, default=5
        Participants per HIT, hence answers per triplet (the paper: at least five).
    hit_size : int, default=40
        Test triplets per HIT (controls come on top). HITs are made as equal as possible, so some
        hold one triplet fewer.
    controls_per_hit : int, default=2
        Control trials per HIT.
    seed : int, default=0
        Seed of the side assignment, the shuffles and the control draws.
    image_display : {"pixelated", "native"}, default="pixelated"
        How the runner shows the images (a study-level setting, kept in ``study.json``): scaled by
        the largest whole number that fits, without smoothing, or at their pixel size.
        ``translucency serve --image-display`` overrides it.
    """

    answers_per_triplet: int = ANSWERS_PER_TRIPLET
    hit_size: int = HIT_SIZE
    controls_per_hit: int = CONTROLS_PER_HIT
    seed: int = 0
    image_display: str = IMAGE_DISPLAY

    def __post_init__(self) -> None:
        if int(self.answers_per_triplet) < 1:
            raise StudyError(f"answers_per_triplet is {self.answers_per_triplet}; it must be at least 1")
        if int(self.hit_size) < 1:
            raise StudyError(f"hit_size is {self.hit_size}; it must be at least 1")
        if int(self.controls_per_hit) < 0:
            raise StudyError(f"controls_per_hit is {self.controls_per_hit}; it cannot be negative")
        if self.image_display not in IMAGE_DISPLAYS:
            raise StudyError(f"image display {self.image_display!r} is unknown: use {' or '.join(IMAGE_DISPLAYS)}")


def all_triplets(stimuli: pd.DataFrame) -> pd.DataFrame:
    """Every (reference, unordered candidate pair) per lighting, in a canonical order.

    Parameters
    ----------
    stimuli : DataFrame
        ``stimulus_id, material_id, lighting``; one stimulus per material and lighting.

    Returns
    -------
    DataFrame
        ``reference, candidate_a, candidate_b, lighting`` (stimulus ids; ``candidate_a`` is the
        first of the pair in ``stimuli`` order, before any side randomisation), ``M * C(M-1, 2)``
        rows per lighting.

    Examples
    --------
    >>> s = pd.DataFrame({"stimulus_id": list("wxyz"), "material_id": list("wxyz"), "lighting": "front"})
    >>> len(all_triplets(s))  # 4 * C(3, 2)
    12
    """
    rows = []
    for lighting, group in stimuli.groupby("lighting", sort=False):
        ids = list(group["stimulus_id"])
        if len(ids) < 3:
            raise StudyError(f"lighting {lighting!r} has {len(ids)} stimuli; a triplet needs at least 3 materials")
        for r in ids:
            others = [s for s in ids if s != r]
            rows.extend((r, a, b, lighting) for a, b in combinations(others, 2))
    return pd.DataFrame(rows, columns=["reference", "candidate_a", "candidate_b", "lighting"])


#: Hues closer than this (degrees) are the same hue of the chromatic design.
HUE_TOLERANCE = 1.0


def chromatic_groups(materials: pd.DataFrame) -> pd.DataFrame:
    """Each material's translucency group and hue, from a ``materials.csv`` table with colour columns.

    Returns
    -------
    DataFrame
        ``material_id, translucency`` (``t01``...: one per distinct ``roughness, sigma_t, albedo,
        g``, in order of first appearance), ``hue`` (OKLab degrees; NaN for a grey albedo) and
        ``hue_group`` (``h01``...: hues within :data:`HUE_TOLERANCE`; '' for grey).

    Raises
    ------
    StudyError
        The table has no ``albedo_r, albedo_g, albedo_b`` (not a chromatic set).
    """
    missing = [c for c in RGB_COLUMNS if c not in materials.columns]
    if missing:
        raise StudyError(
            f"a chromatic design needs a stimulus set with colour columns {', '.join(RGB_COLUMNS)} in "
            "materials.csv (render one with translucency render --chromatic or --materials with them)"
        )
    params = materials[list(PARAMETERS)].astype(float).round(9)
    keys = [tuple(row) for row in params.to_numpy()]
    translucency_ids: dict[tuple, str] = {}
    for key in keys:
        translucency_ids.setdefault(key, f"t{len(translucency_ids) + 1:02d}")
    hues, hue_groups, centres = [], [], []
    for rgb in materials[list(RGB_COLUMNS)].astype(float).to_numpy():
        _, chroma, hue = oklch_of(rgb)
        if chroma < 1e-6:
            hues.append(float("nan"))
            hue_groups.append("")
            continue
        hues.append(hue)
        for i, centre in enumerate(centres):
            if abs((hue - centre + 180.0) % 360.0 - 180.0) <= HUE_TOLERANCE:
                hue_groups.append(f"h{i + 1:02d}")
                break
        else:
            centres.append(hue)
            hue_groups.append(f"h{len(centres):02d}")
    return pd.DataFrame(
        {
            "material_id": materials["material_id"].astype(str).to_numpy(),
            "translucency": [translucency_ids[k] for k in keys],
            "hue": hues,
            "hue_group": hue_groups,
        }
    )


def chromatic_triplets(stimuli: pd.DataFrame, groups: pd.DataFrame) -> pd.DataFrame:
    """Every (reference, same translucency other hue, other translucency same hue) triplet per lighting.

    Parameters
    ----------
    stimuli : DataFrame
        ``stimulus_id, material_id, lighting``.
    groups : DataFrame
        :func:`chromatic_groups` of the set's materials.

    Returns
    -------
    DataFrame
        ``reference, candidate_a, candidate_b, lighting``: ``candidate_a`` is the same translucency
        in another hue, ``candidate_b`` another translucency in the reference's hue (before any side
        randomisation). For T translucencies each in the same H hues: ``T H (H-1) (T-1)`` per lighting.
        Grey stimuli take no part.

    Raises
    ------
    StudyError
        No triplet can be made under a lighting (hues not shared by two translucencies, or one hue
        per translucency).
    """
    info = groups.set_index("material_id")
    rows = []
    for lighting, group in stimuli.groupby("lighting", sort=False):
        table = group.assign(
            translucency=group["material_id"].map(info["translucency"]),
            hue_group=group["material_id"].map(info["hue_group"]),
        )
        table = table[table["hue_group"] != ""]
        for _, ref in table.iterrows():
            same_t = table[(table["translucency"] == ref["translucency"]) & (table["hue_group"] != ref["hue_group"])]
            same_h = table[(table["hue_group"] == ref["hue_group"]) & (table["translucency"] != ref["translucency"])]
            rows.extend(
                (ref["stimulus_id"], a, b, lighting) for a in same_t["stimulus_id"] for b in same_h["stimulus_id"]
            )
        if not any(r[3] == lighting for r in rows):
            raise StudyError(
                f"lighting {lighting!r}: no chromatic triplet (a material in one hue, the same translucency in "
                "another, another translucency in the same hue): render several materials each in the same hues "
                "(translucency.stimuli.materials.hue_variants; docs/chromatic.md)"
            )
    return pd.DataFrame(rows, columns=["reference", "candidate_a", "candidate_b", "lighting"])


def make_design(
    stimuli: pd.DataFrame, spec: DesignSpec = DesignSpec(), *, triplets: pd.DataFrame | None = None
) -> pd.DataFrame:
    """The design table: triplets with randomised sides, packed into HITs with control trials.

    Parameters
    ----------
    stimuli : DataFrame
        ``stimulus_id, material_id, lighting`` (one stimulus per material and lighting).
    spec : DesignSpec
    triplets : DataFrame, optional
        ``reference, candidate_a, candidate_b, lighting`` to pack (default :func:`all_triplets`;
        :func:`chromatic_triplets` for the chromatic design).

    Returns
    -------
    DataFrame
        One row per trial, columns :data:`~translucency.studies.io.DESIGN_COLUMNS`:
        ``hit_id`` (``h001``...), ``trial_id`` (``t00001``... for triplets, ``c0001``... for
        controls; unique in the design), ``position`` (1-based page order within the HIT),
        ``reference, candidate_a, candidate_b`` (stimulus ids), ``lighting``, ``is_control`` (bool),
        ``expected`` (``a``/``b`` on controls: the side showing the reference; '' otherwise).
    """
    rng = np.random.default_rng(spec.seed)
    triplets = all_triplets(stimuli) if triplets is None else triplets.reset_index(drop=True)
    swap = rng.random(len(triplets)) < 0.5
    a = np.where(swap, triplets["candidate_b"], triplets["candidate_a"])
    b = np.where(swap, triplets["candidate_a"], triplets["candidate_b"])
    triplets = triplets.assign(candidate_a=a, candidate_b=b)
    width = len(str(len(triplets)))
    triplets.insert(0, "trial_id", [f"t{i + 1:0{width}d}" for i in range(len(triplets))])
    triplets["is_control"] = False
    triplets["expected"] = ""

    order = rng.permutation(len(triplets))
    n_hits = math.ceil(len(triplets) / spec.hit_size)
    chunks = np.array_split(order, n_hits)
    by_lighting = {lt: list(g["stimulus_id"]) for lt, g in stimuli.groupby("lighting", sort=False)}
    lightings = list(by_lighting)
    hit_width = max(3, len(str(n_hits)))
    control_width = max(4, len(str(n_hits * spec.controls_per_hit)))
    frames = []
    control_no = 0
    for h, chunk in enumerate(chunks):
        hit = triplets.iloc[chunk].copy()
        controls = []
        for _ in range(spec.controls_per_hit):
            control_no += 1
            lighting = lightings[rng.integers(len(lightings))]
            ref, other = rng.choice(by_lighting[lighting], size=2, replace=False)
            ref_left = bool(rng.random() < 0.5)
            controls.append(
                {
                    "trial_id": f"c{control_no:0{control_width}d}",
                    "reference": ref,
                    "candidate_a": ref if ref_left else other,
                    "candidate_b": other if ref_left else ref,
                    "lighting": lighting,
                    "is_control": True,
                    "expected": "a" if ref_left else "b",
                }
            )
        hit = pd.concat([hit, pd.DataFrame(controls, columns=hit.columns)], ignore_index=True)
        hit = hit.iloc[rng.permutation(len(hit))].reset_index(drop=True)
        hit.insert(0, "hit_id", f"h{h + 1:0{hit_width}d}")
        hit["position"] = np.arange(1, len(hit) + 1)
        frames.append(hit)
    design = pd.concat(frames, ignore_index=True)
    design["is_control"] = design["is_control"].astype(bool)
    return design.loc[:, list(DESIGN_COLUMNS)]


def select_stimuli(
    stimulus_table: pd.DataFrame,
    material_ids: Sequence[str],
    materials: str | int | None,
    lightings: Sequence[str] | None,
) -> pd.DataFrame:
    """The stimuli of the chosen materials and lightings (one per material and lighting).

    ``materials``: None (all), a count (the first N in ``materials.csv`` order) or a comma-separated
    list of material ids.

    Raises
    ------
    StudyError
        Unknown material or lighting, fewer than 3 materials, or a material missing a lighting.
    """
    chosen: list[str]
    if materials is None or str(materials).strip() == "":
        chosen = list(material_ids)
    elif str(materials).strip().isdigit():
        n = int(str(materials).strip())
        if n < 3 or n > len(material_ids):
            raise StudyError(f"--count {n}: choose between 3 and {len(material_ids)} materials")
        chosen = list(material_ids[:n])
    else:
        chosen = [m.strip() for m in str(materials).split(",") if m.strip()]
        unknown = [m for m in chosen if m not in material_ids]
        if unknown:
            raise StudyError(
                f"--material-ids names unknown material id(s) {', '.join(unknown[:5])}; the set has {', '.join(material_ids[:8])}..."
            )
    if len(set(chosen)) < 3:
        raise StudyError(f"a 2AFC design needs at least 3 materials; got {len(set(chosen))}")
    table = stimulus_table.assign(
        material_id=stimulus_table["material_id"].astype(str),
        lighting=stimulus_table["lighting"].astype(str),
        stimulus_id=stimulus_table["stimulus_id"].astype(str),
    )
    available = list(dict.fromkeys(table["lighting"]))
    use_lightings = list(lightings) if lightings else available
    unknown_l = [lt for lt in use_lightings if lt not in available]
    if unknown_l:
        raise StudyError(f"unknown lighting(s) {', '.join(unknown_l)}; the stimulus set has {', '.join(available)}")
    rows = []
    for lighting in use_lightings:
        for m in dict.fromkeys(chosen):
            match = table[(table["material_id"] == m) & (table["lighting"] == lighting)]
            if match.empty:
                raise StudyError(
                    f"material {m} has no stimulus under lighting {lighting}; re-render it or leave it out"
                )
            rows.append(match.iloc[0])
    return pd.DataFrame(rows).reset_index(drop=True)


def _write_study_png(stimulus_set: Any, row: pd.Series, path: Path) -> None:
    """Write the participant-facing PNG of a stimulus: its PNG preview as is, else its image display-encoded."""
    from ...images import read_image, write_png

    preview = str(row.get("preview", "") or "")
    source = stimulus_set.root / preview
    if preview and preview != "nan" and source.suffix.lower() == ".png" and source.is_file():
        atomic_write_bytes(path, source.read_bytes())
    else:
        write_png(path, read_image(stimulus_set.image_path(row)))


def create_study(
    stimuli_dir: str | os.PathLike,
    out_dir: str | os.PathLike,
    *,
    materials: str | int | None = None,
    lightings: Sequence[str] | None = None,
    spec: DesignSpec = DesignSpec(),
    chromatic: bool = False,
) -> dict[str, Any]:
    """Design a study from a stimulus set and write the study folder (see :mod:`.io`).

    With ``chromatic`` the triplets are :func:`chromatic_triplets` (hue change against translucency
    change; the set needs colour columns), the study's ``stimuli.csv`` gains ``translucency`` and
    ``hue`` and ``study.json`` says ``"design": "chromatic"``.

    Returns
    -------
    dict
        ``study, materials, lightings, triplets, controls, hits, trials_per_hit`` (min..max),
        ``answers_per_triplet, answers_needed`` (triplet answers = triplets x answers per triplet).
    """
    from ...stimuli.io import read_stimulus_set

    stimulus_set = read_stimulus_set(stimuli_dir)
    stimuli = select_stimuli(stimulus_set.stimuli, stimulus_set.material_ids, materials, lightings)
    groups = chromatic_groups(stimulus_set.materials) if chromatic else None
    triplets = chromatic_triplets(stimuli, groups) if chromatic else None
    design = make_design(stimuli, spec, triplets=triplets)
    out = ensure_writable_dir(out_dir)
    images = out / "images"
    images.mkdir(exist_ok=True)
    for _, row in stimuli.iterrows():
        _write_study_png(stimulus_set, row, images / f"{row['stimulus_id']}.png")
    study_stimuli = pd.DataFrame(
        {
            "stimulus_id": stimuli["stimulus_id"],
            "material_id": stimuli["material_id"],
            "lighting": stimuli["lighting"],
            "image": [f"images/{s}.png" for s in stimuli["stimulus_id"]],
            "source": [str(stimulus_set.image_path(r).resolve()) for _, r in stimuli.iterrows()],
        }
    )
    if groups is not None:
        info = groups.set_index("material_id")
        study_stimuli["translucency"] = study_stimuli["material_id"].map(info["translucency"]).to_numpy()
        study_stimuli["hue"] = study_stimuli["material_id"].map(info["hue"]).round(3).to_numpy()
    material_ids = list(dict.fromkeys(stimuli["material_id"]))
    lighting_list = list(dict.fromkeys(stimuli["lighting"]))
    sizes = design.groupby("hit_id").size()
    n_triplets = int((~design["is_control"]).sum())
    config = {
        **asdict(spec),
        "assignments_per_hit": spec.answers_per_triplet,
        "stimuli_dir": str(Path(stimuli_dir).resolve()),
        "materials": material_ids,
        "lightings": lighting_list,
        "triplets": n_triplets,
        "hits": int(len(sizes)),
    }
    if chromatic:
        config["design"] = "chromatic"
        config["candidates"] = "candidate sides are randomised; stimuli.csv's translucency and hue tell which is which"
    write_design(out, design, config, study_stimuli)
    source_files = [stimulus_set.root / "stimuli.csv", stimulus_set.root / "materials.csv"]
    write_provenance(out, config=config, seeds={"design": spec.seed}, inputs_hash=hash_files(source_files))
    return {
        "study": str(out),
        "materials": len(material_ids),
        "lightings": lighting_list,
        "triplets": n_triplets,
        "controls": int(design["is_control"].sum()),
        "hits": int(len(sizes)),
        "trials_per_hit": f"{sizes.min()}..{sizes.max()}" if sizes.min() != sizes.max() else str(sizes.min()),
        "answers_per_triplet": spec.answers_per_triplet,
        "image_display": spec.image_display,
        "answers_needed": n_triplets * spec.answers_per_triplet,
        **({"design": "chromatic"} if chromatic else {}),
    }
