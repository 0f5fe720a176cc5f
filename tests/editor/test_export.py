"""Exports of a material: JSON, Mitsuba fragment (XML and dict), Blender recipe."""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import pytest

from translucency.editor.export import (
    blender_recipe, blender_script, material_json, mitsuba_fragment_dict, mitsuba_fragment_xml,
)
from translucency.stimuli.materials import Material

M = Material(roughness=0.09, sigma_t=25.0, albedo=0.8, g=-0.4)


def test_json_has_parameters_and_reduced_coefficients():
    out = material_json(M, extra={"manifold_point": [0.1, 0.2]})
    assert out["roughness"] == 0.09 and out["ior"] == 1.5
    # first-order similarity: sigma_t* = sigma_t (1 - albedo g)
    assert out["sigma_t_reduced"] == pytest.approx(25.0 * (1 - 0.8 * -0.4))
    assert out["manifold_point"] == [0.1, 0.2]


def test_mitsuba_xml_states_the_material():
    root = ET.fromstring(mitsuba_fragment_xml(M, shape_filename="lucy.ply"))
    assert root.tag == "shape"
    bsdf = root.find("bsdf")
    assert bsdf.get("type") == "roughdielectric"
    values = {e.get("name"): e.get("value") for e in bsdf}
    assert values["distribution"] == "ggx" and float(values["alpha"]) == 0.09 and float(values["int_ior"]) == 1.5
    medium = root.find("medium")
    assert medium.get("name") == "interior"
    rgb = {e.get("name"): e.get("value") for e in medium.findall("rgb")}
    assert [float(v) for v in rgb["sigma_t"].split(",")] == [25.0] * 3
    assert [float(v) for v in rgb["albedo"].split(",")] == [0.8] * 3
    assert float(medium.find("phase/float").get("value")) == -0.4


def test_mitsuba_dict_matches_the_scene_builder():
    # The fragment must describe the object exactly as the stimuli pipeline renders it.
    from translucency.stimuli.lighting import get_lighting
    from translucency.stimuli.scene import build_scene

    class Ball:
        name, key = "ball", "ball"

        def shape_dict(self):
            return {"type": "sphere"}

    obj = build_scene(M, Ball(), get_lighting("side"), width=8, height=8, spp=1)["obj"]
    frag = mitsuba_fragment_dict(M)
    assert frag["bsdf"]["alpha"] == obj["bsdf"]["alpha"]
    assert frag["bsdf"]["int_ior"] == obj["bsdf"]["int_ior"]
    assert frag["interior"]["phase"]["g"] == obj["interior"]["phase"]["g"]
    assert frag["interior"]["sample_emitters"] == obj["interior"]["sample_emitters"]


def test_blender_mapping():
    recipe = blender_recipe(M, object_size=2.0)
    glass = recipe["nodes"]["Glass BSDF"]["inputs"]
    volume = recipe["nodes"]["Principled Volume"]["inputs"]
    # Cycles squares its roughness (alpha = r^2), so r = sqrt(alpha).
    assert glass["Roughness"] == pytest.approx(math.sqrt(0.09)) and glass["IOR"] == 1.5
    assert volume["Density"] == pytest.approx(12.5)  # sigma_t per unit of a size-1 object
    assert volume["Color"][:3] == [0.8] * 3 and volume["Anisotropy"] == -0.4
    assert volume["Absorption Color"][:3] == [0.0] * 3
    assert ["Principled Volume", "Volume", "Material Output", "Volume"] in recipe["links"]
    script = blender_script(M)
    compile(script, "blender.py", "exec")  # valid Python
    assert "ShaderNodeVolumePrincipled" in script


def test_blender_rejects_bad_object_size():
    with pytest.raises(ValueError, match="object_size"):
        blender_recipe(M, object_size=0)
