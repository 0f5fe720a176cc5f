"""``translucency serve``: the editor (``--manifold``), the editing study (``--user-study``) and the
self-hosted 2AFC runner (``--study``), on loopback by default.

An admin token is generated (or taken from ``--token``) and printed at start; admin pages and exports
need it.
"""

from __future__ import annotations

import argparse
import errno
import secrets
import socket
import sys
from pathlib import Path

from translucency._web import admin_token_problem
from translucency.cli import given

# the editor's preview defaults, from a module that imports nothing (the parser loads no FastAPI)
import translucency.editor.defaults as editor_defaults
from translucency.errors import TranslucencyError

__all__ = ["register", "build_app", "listen_socket"]


def register(top: argparse._SubParsersAction, groups: dict) -> None:
    from translucency.cli import add_command

    p = add_command(
        top, "serve", _serve, "serve the editor, the editing study or the 2AFC study runner", hold_warnings=False
    )  # it runs until stopped: its warnings are shown as they come
    mode = p.add_argument_group("what to serve (one of)")
    mode.add_argument("--manifold", type=Path, metavar="DIR", help="manifold folder: serve the editor")
    mode.add_argument("--user-study", type=Path, metavar="TOML", help="TOML file: run the editing study")
    mode.add_argument("--study", type=Path, metavar="DIR", help="2AFC study folder: run it for participants")
    p.add_argument(
        "--host", default="127.0.0.1", metavar="ADDRESS", help="address to listen on (default: loopback only)"
    )
    p.add_argument(
        "--port",
        type=int,
        default=8000,
        metavar="PORT",
        help="TCP port (default %(default)s; 0: any free one, printed at start)",
    )
    p.add_argument(
        "--db",
        type=Path,
        metavar="SQLITE",
        help="SQLite file for answers and events (default: inside the study or manifold folder)",
    )
    p.add_argument(
        "--token", metavar="TOKEN", help="admin token, at least 8 characters (default: a random one, printed at start)"
    )
    p.add_argument(
        "--geometry",
        metavar="NAME|PATH",
        help=f"editor preview geometry: a built-in name or a mesh path (default {editor_defaults.PREVIEW_GEOMETRY})",
    )
    p.add_argument("--cache", type=Path, metavar="DIR", help="render cache folder for the preview")
    p.add_argument(
        "--preview-size",
        type=int,
        metavar="PX",
        help=f"editor preview resolution in pixels (default {editor_defaults.PREVIEW_SIZE})",
    )
    p.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help="editor: previews rendered at once, one render process each (default: the machine's cores)",
    )
    p.add_argument(
        "--preview-spp",
        type=int,
        metavar="N",
        help=f"editor preview: samples per pixel at which refinement stops (default {editor_defaults.PREVIEW_SPP})",
    )
    p.add_argument(
        "--completion-url",
        metavar="URL",
        help="2AFC runner: where the done page sends participants, {code} = "
        "completion code (default with --completion-code: https://app.prolific.com/submissions/complete?cc={code})",
    )
    p.add_argument(
        "--completion-code",
        metavar="CODE",
        help="2AFC runner: the Prolific study's completion code; every "
        "participant gets it and is redirected to Prolific (default: a random code per participant, as MTurk)",
    )
    p.add_argument(
        "--image-display",
        choices=("pixelated", "native"),
        help="2AFC runner: images scaled by a whole number without smoothing, or at their pixel size "
        "(default: the study's setting, 'study design --image-display')",
    )


# Options only one mode reads (dest -> the modes' dests): given with another mode they would be ignored.
_MODE_OPTIONS = {
    "completion_url": ("study",),
    "completion_code": ("study",),
    "image_display": ("study",),
    "preview_size": ("manifold", "user_study"),
    "preview_spp": ("manifold", "user_study"),
    "workers": ("manifold", "user_study"),
}


def _check_mode(args: argparse.Namespace) -> None:
    modes = [m for m in ("manifold", "user_study", "study") if getattr(args, m, None) is not None]
    if len(modes) != 1:
        raise TranslucencyError("serve needs exactly one of --manifold, --user-study or --study")
    for dest, needs in _MODE_OPTIONS.items():
        if getattr(args, dest, None) is not None and modes[0] not in needs:
            wanted = " or ".join("--" + m.replace("_", "-") for m in needs)
            raise TranslucencyError(
                f"--{dest.replace('_', '-')} is read only with {wanted}; --{modes[0].replace('_', '-')} would ignore it"
            )


def build_app(args: argparse.Namespace, token: str):
    """The FastAPI app for the chosen mode (used by the command and by tests)."""
    _check_mode(args)
    if args.study is not None:
        from translucency.studies.triplets.runner import create_app

        db = args.db or Path(args.study) / "responses.sqlite"
        return create_app(
            Path(args.study),
            db_path=db,
            admin_token=token,
            completion_url=getattr(args, "completion_url", None),
            completion_code=getattr(args, "completion_code", None),
            image_display=getattr(args, "image_display", None),
        )
    from translucency.editor.server import create_app

    return create_app(
        manifold_dir=args.manifold,
        user_study_config=args.user_study,
        db_path=args.db,
        admin_token=token,
        cache_dir=args.cache,
        workers=getattr(args, "workers", None),  # None: the machine's cores
        **given(args, *(name for name in ("geometry", "preview_size", "preview_spp") if hasattr(args, name))),
    )


def listen_socket(host: str, port: int) -> socket.socket:
    """A TCP socket listening on ``host:port`` (0: the OS picks a port), or one clear
    :class:`TranslucencyError` for a bad port, an unknown host or an address in use.

    Bound before the app is built, so that a port in use fails before anything is created (a
    study's ``responses.sqlite``) or printed. Listening at once, so that a client who connects as
    soon as "serving on" is printed waits in the backlog until uvicorn accepts, rather than being
    refused (uvicorn only calls ``listen`` once its start-up is done).
    """
    if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
        raise TranslucencyError(f"--port {port} is not a TCP port; use 1..65535 (or 0 for any free one)")
    try:
        family, kind, proto, _, address = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)[0]
    except (socket.gaierror, UnicodeError) as exc:
        raise TranslucencyError(f"--host {host!r} is not an address this machine can listen on ({exc})") from None
    sock = socket.socket(family, kind, proto)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as uvicorn does: restart after a kill
        sock.bind(address)
        sock.listen(2048)  # uvicorn's default backlog
    except OSError as exc:
        sock.close()
        why = (
            "is in use by another program; stop it or pick another --port"
            if exc.errno == errno.EADDRINUSE
            else f"cannot be used ({exc.strerror or exc})"
        )
        raise TranslucencyError(f"cannot listen on {host}:{port}: the address {why}") from None
    return sock


def _serve(args: argparse.Namespace) -> dict:
    token = args.token or secrets.token_urlsafe(16)
    _check_mode(args)
    problem = admin_token_problem(token)
    if problem:
        raise TranslucencyError(f"--token: {problem}")
    sock = listen_socket(args.host, args.port)
    try:
        app = build_app(args, token)
        import uvicorn

        port = sock.getsockname()[1]
        host = f"[{args.host}]" if ":" in args.host else args.host
        print(f"translucency: serving on http://{host}:{port}/  admin token: {token}", file=sys.stderr, flush=True)
        server = uvicorn.Server(uvicorn.Config(app, log_level="warning"))
        try:
            server.run(sockets=[sock])
        except SystemExit:  # uvicorn's exit when the app's start-up fails (its log says why)
            raise TranslucencyError("the server could not start; see the message above") from None
    finally:
        sock.close()
    return {"served": True}
