"""The ``translucency`` command: parse, call one library function, print its result.

Each area registers its own subcommands (``<area>/_cli.py``: ``register(top, groups)``); this module
only builds the parser, prints results (a ``key: value`` summary, or one JSON object with
``--json``) and turns a :class:`TranslucencyError` into one line on stderr and exit status 1.
"""
from __future__ import annotations

import argparse
import importlib
import json
import sys
from typing import Any, Callable, Mapping, Sequence

from ._io import json_default
from .errors import TranslucencyError

__all__ = ["main", "build_parser", "add_command"]

# Modules whose ``register(top, groups)`` adds subcommands, in the order they appear in --help.
_COMMAND_MODULES = (
    "translucency.stimuli._cli",      # render
    "translucency.metrics._cli",      # distances
    "translucency.studies._cli",      # study design|export|import|filter|accuracy|simulate|table|agreement
    "translucency.analysis._cli",     # analyze user-study, study import-sessions
    "translucency.manifold._cli",     # manifold build|stability|compare|grid|invert
    "translucency.editor._cli",       # study export-sessions
    "translucency.reports._cli",      # report, demo
    "translucency._serve_cli",        # serve
)

# Subcommand groups that several modules add to.
_GROUPS = {
    "study": "2AFC and editing studies: design, export, import, filter, accuracy, simulate",
    "manifold": "the perceptual manifold: build, stability, compare, grid, invert",
    "analyze": "statistics of logged user studies",
}


def _json_or_str(obj: Any) -> Any:
    try:
        return json_default(obj)
    except TypeError:
        return str(obj)


def add_command(
    subparsers: argparse._SubParsersAction,
    name: str,
    func: Callable[[argparse.Namespace], Mapping[str, Any]],
    help: str,
    **kwargs: Any,
) -> argparse.ArgumentParser:
    """Add subcommand ``name`` whose handler ``func(args)`` returns a JSON-able mapping.

    Every subcommand gets ``--json`` (print the mapping as one JSON object on stdout).
    """
    parser = subparsers.add_parser(name, help=help, description=help, **kwargs)
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    parser.set_defaults(func=func)
    return parser


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="translucency",
        description="Perception and editing of translucent materials.",
    )
    from . import __version__

    parser.add_argument("--version", action="version", version=f"translucency {__version__}")
    top = parser.add_subparsers(dest="command", metavar="COMMAND")
    groups = {}
    for name, help_text in _GROUPS.items():
        group_parser = top.add_parser(name, help=help_text, description=help_text)
        groups[name] = group_parser.add_subparsers(dest=f"{name}_command", metavar="SUBCOMMAND")
        group_parser.set_defaults(func=None, _group_parser=group_parser)
    for module_name in _COMMAND_MODULES:
        importlib.import_module(module_name).register(top, groups)
    return parser


def _print_text(result: Mapping[str, Any]) -> None:
    text = result.get("_text") if isinstance(result, Mapping) else None
    if text:
        print(text)
        return
    for key, value in result.items():
        if key.startswith("_"):
            continue
        if isinstance(value, (dict, list, tuple)):
            value = json.dumps(value, default=_json_or_str)
        print(f"{key}: {value}")


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    func = getattr(args, "func", None)
    if func is None:
        (getattr(args, "_group_parser", None) or parser).print_help(sys.stderr)
        return 2
    try:
        result = func(args) or {}
    except TranslucencyError as exc:
        print(f"translucency: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("translucency: interrupted", file=sys.stderr)
        return 130
    if getattr(args, "json", False):
        public = {k: v for k, v in result.items() if not k.startswith("_")}
        print(json.dumps(public, default=_json_or_str))
    else:
        _print_text(result)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
