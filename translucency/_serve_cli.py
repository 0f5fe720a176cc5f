"""``translucency serve``: the editor (``--manifold``), the editing study (``--user-study``) and the
self-hosted 2AFC runner (``--study``), on loopback by default.

An admin token is generated (or taken from ``--token``) and printed at start; admin pages and exports
need it.
"""
from __future__ import annotations

import argparse
import secrets
import sys
from pathlib import Path

from .errors import TranslucencyError

__all__ = ["register"]


def register(top: argparse._SubParsersAction, groups: dict) -> None:
    from .cli import add_command

    p = add_command(top, "serve", _serve, "serve the editor, the editing study or the 2AFC study runner")
    mode = p.add_argument_group("what to serve (one of)")
    mode.add_argument("--manifold", type=Path, help="manifold folder: serve the editor")
    mode.add_argument("--user-study", type=Path, metavar="CONFIG", help="TOML file: run the editing study")
    mode.add_argument("--study", type=Path, metavar="STUDY", help="2AFC study folder: run it for participants")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default: loopback only)")
    p.add_argument("--port", type=int, default=8000)
    p.add_argument("--db", type=Path, help="SQLite file for answers and events (default: inside the study or manifold folder)")
    p.add_argument("--token", help="admin token (default: a random one, printed at start)")
    p.add_argument("--geometry", default="statue", help="editor preview geometry: a built-in name or a mesh path")
    p.add_argument("--cache", type=Path, help="render cache folder for the preview")
    p.add_argument("--preview-size", type=int, help="editor preview resolution in pixels (default 128)")
    p.add_argument("--preview-spp", type=int, help="editor preview: samples per pixel at which refinement stops (default 64)")
    p.add_argument("--completion-url", help="2AFC runner: link on the done page, {code} = completion code "
                   "(e.g. https://app.prolific.com/submissions/complete?cc={code})")


def build_app(args: argparse.Namespace, token: str):
    """The FastAPI app for the chosen mode (used by the command and by tests)."""
    modes = [m for m in ("manifold", "user_study", "study") if getattr(args, m) is not None]
    if len(modes) != 1:
        raise TranslucencyError("serve needs exactly one of --manifold, --user-study or --study")
    if args.study is not None:
        from .studies.runner import create_app

        db = args.db or Path(args.study) / "responses.sqlite"
        return create_app(Path(args.study), db_path=db, admin_token=token, completion_url=getattr(args, "completion_url", None))
    from .editor.server import create_app

    return create_app(
        manifold_dir=args.manifold,
        user_study_config=args.user_study,
        db_path=args.db,
        admin_token=token,
        geometry=args.geometry,
        cache_dir=args.cache,
        **{k: v for k, v in (("preview_size", getattr(args, "preview_size", None)),
                             ("preview_spp", getattr(args, "preview_spp", None))) if v is not None},
    )


def _serve(args: argparse.Namespace) -> dict:
    token = args.token or secrets.token_urlsafe(16)
    app = build_app(args, token)
    import uvicorn

    print(f"translucency: serving on http://{args.host}:{args.port}/  admin token: {token}", file=sys.stderr, flush=True)
    uvicorn.run(app, host=args.host, port=args.port, log_level="warning")
    return {"served": True}
