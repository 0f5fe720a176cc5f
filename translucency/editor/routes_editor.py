"""Routes of the editor alone (``translucency serve --manifold``): its pages and the material exports."""
from __future__ import annotations

import json

from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse, JSONResponse, Response

from ..errors import EditorError
from .arguments import finite_arg, material_from_query
from .export import blender_recipe, blender_script, material_json, mitsuba_fragment_dict, mitsuba_fragment_xml
from .settings import Settings
from .views import attachment, page

__all__ = ["router", "EXPORT_KINDS"]

#: The material downloads of ``/api/export/{kind}``.
EXPORT_KINDS = ("json", "mitsuba.xml", "mitsuba.json", "blender.json", "blender.py")
_STEM = "translucency-material"

router = APIRouter()


@router.get("/")
def editor_page() -> HTMLResponse:
    return page("editor.html", mode="editor", interface="manifold")


@router.get("/sliders")
def sliders_page() -> HTMLResponse:
    return page("editor.html", mode="editor", interface="sliders")


@router.get("/api/export/{kind}")
def export(kind: str, request: Request, s: Settings) -> Response:
    q = request.query_params
    if kind not in EXPORT_KINDS:  # before the parameters: an unknown export is a 404 whatever they are
        return JSONResponse({"detail": f"unknown export {kind[:40]!r}; use {', '.join(EXPORT_KINDS)}"}, status_code=404)
    material = material_from_query(q)
    if kind == "json":
        extra = {}
        if "x" in q and "y" in q:
            extra = {"manifold_point": [finite_arg("x", q["x"]), finite_arg("y", q["y"])], "manifold": str(s.manifold_dir)}
        body = json.dumps(material_json(material, extra=extra), indent=2)
        return Response(body, media_type="application/json", headers=attachment(f"{_STEM}.json"))
    if kind == "mitsuba.xml":
        return Response(mitsuba_fragment_xml(material), media_type="application/xml", headers=attachment(f"{_STEM}.xml"))
    if kind == "mitsuba.json":
        body = json.dumps(mitsuba_fragment_dict(material), indent=2)
        return Response(body, media_type="application/json", headers=attachment(f"{_STEM}-mitsuba.json"))
    size = finite_arg("object_size", q.get("object_size", 1.0))  # blender.json or blender.py
    if size <= 0:
        raise EditorError(f"object_size={size} must be positive (Blender units)")
    if kind == "blender.json":
        body = json.dumps(blender_recipe(material, object_size=size), indent=2)
        return Response(body, media_type="application/json", headers=attachment(f"{_STEM}-blender.json"))
    return Response(blender_script(material, object_size=size), media_type="text/x-python",
                    headers=attachment(f"{_STEM}-blender.py"))
