"""The ``translucency`` command: parse, call one library function, print its result.

Each area's subcommands are registered by one module here (``cli/<area>.py``: ``register(top, groups)``); this module
only builds the parser, prints results (a ``key: value`` summary, or one JSON object with
``--json``) and turns a :class:`TranslucencyError` into one line on stderr and exit status 1.
A bad argument (``--count abc``, an unknown choice, a missing option) gets the same one line and
status 1 instead of argparse's usage block. Before a handler runs, the inputs and outputs each
subcommand declared (:func:`add_command`) go through :func:`translucency._io.check_outputs_apart`
and :func:`translucency._io.check_output_folder_owner`, so no command writes over what it reads or
into another command's folder, and its outputs are locked against a second writer. Warnings of
NumPy, torch and the like are held until the command succeeds (a failure prints its one line
alone). NaN and infinities print as JSON ``null``; a reader that closes the pipe early
(``| head -c 600``) ends the command quietly. Ctrl-C and SIGTERM (``kill PID``) end a command
through its ``finally`` blocks, so its locks are removed and what it wrote resumes, with one line
and status 130 or 143.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import json
import math
import os
import sys
import warnings
from typing import Any, Callable, Iterator, Mapping, Sequence

from translucency._io import (
    check_output_folder_owner,
    check_outputs_apart,
    json_default,
    output_lock,
    recording_command,
)
from translucency._signals import sigterm_raises, sigterm_received
from translucency.errors import TranslucencyError

__all__ = [
    "main",
    "build_parser",
    "add_command",
    "add_deprecated_alias",
    "deferred",
    "given",
    "DeprecatedAlias",
    "STIMULUS_SET_FILES",
    "STUDY_FILES",
    "MANIFOLD_FILES",
]

# Modules whose ``register(top, groups)`` adds subcommands, in the order they appear in --help.
_COMMAND_MODULES = (
    "translucency.cli.stimuli",  # render
    "translucency.cli.metrics",  # distances
    "translucency.cli.studies",  # study design|export|import|filter|accuracy|simulate|table|agreement
    "translucency.cli.analysis",  # analyze user-study, study import-sessions
    "translucency.cli.manifold",  # manifold build|stability|compare|grid|invert
    "translucency.cli.human_space",  # study embed, manifold compare-human
    "translucency.cli.learned_metric",  # study learn-metric
    "translucency.cli.editor",  # study export-sessions
    "translucency.cli.reports",  # report, demo
    "translucency.cli.reproduce",  # reproduce
    "translucency.cli.serve",  # serve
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


class _ArgumentError(Exception):
    """argparse's complaint about the command line, as one line."""


class _Parser(argparse.ArgumentParser):
    """argparse with errors raised (one ``translucency: ...`` line in :func:`main`), not printed
    with the usage block and exit status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        command = f"{self.prog.split(' ', 1)[1]}: " if " " in self.prog else ""
        raise _ArgumentError(f"{command}{message} (see {self.prog} --help)")


class _Deferred(Sequence[Any]):
    """A sequence read from ``module.attr`` (called when ``attr`` is callable) the first time it is
    used: argparse ``choices`` and the path specs of :func:`add_command`, so that building the
    parser imports no area's modules (NumPy, pandas, ...); ``translucency --help`` stays fast."""

    def __init__(self, module: str, attr: str) -> None:
        self._where = (module, attr)
        self._value: tuple | None = None

    def _get(self) -> tuple:
        if self._value is None:
            value = getattr(importlib.import_module(self._where[0]), self._where[1])
            self._value = tuple(value() if callable(value) else value)
        return self._value

    def __getitem__(self, index):  # type: ignore[override]
        return self._get()[index]

    def __len__(self) -> int:
        return len(self._get())

    def __contains__(self, item: object) -> bool:
        return item in self._get()

    def __iter__(self):
        return iter(self._get())

    def __repr__(self) -> str:
        return f"deferred({self._where[0]}:{self._where[1]})"


def deferred(module: str, attr: str) -> Sequence[Any]:
    """``module.attr`` (or ``module.attr()``), read on first use. An option with these ``choices``
    needs an explicit ``metavar``: argparse lists the choices of one without, which would import
    ``module`` while the parser is built; say ``%(choices)s`` in its help instead."""
    return _Deferred(module, attr)


# The files of the folders several commands read or write (add_command's path specs), read on first use.
STIMULUS_SET_FILES = deferred("translucency.stimuli.io", "STIMULUS_SET_FILES")
STUDY_FILES = deferred("translucency.studies.io", "STUDY_FILES")
MANIFOLD_FILES = deferred("translucency.manifold.io", "MANIFOLD_FILES")


def given(args: argparse.Namespace, *names: str) -> dict[str, Any]:
    """The options of ``names`` that were given (not None), as keyword arguments: an absent option
    leaves the library function's own default, of which the parser keeps no copy."""
    return {n: getattr(args, n) for n in names if getattr(args, n) is not None}


def named(args: argparse.Namespace, *names: str) -> dict[str, Any]:
    """``name=args.name`` for each of ``names``, as keyword arguments; unlike :func:`given`, an
    option left out passes its None (the function's own "not given")."""
    return {n: getattr(args, n) for n in names}


class DeprecatedAlias(argparse.Action):
    """An option's old spelling, kept for one release: hidden from ``--help``, it sets the new
    option's value and prints one warning line on stderr."""

    def __init__(self, option_strings, dest, *, new: str, **kwargs: Any) -> None:
        super().__init__(option_strings, dest, **kwargs)
        self.new = new

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        print(
            f"translucency: warning: {option_string} is deprecated and goes in the next release; use {self.new}",
            file=sys.stderr,
        )
        setattr(namespace, self.dest, values)


def add_deprecated_alias(
    parser: argparse.ArgumentParser, old: str, new: argparse.Action, *, use: str | None = None
) -> None:
    """Accept ``old`` as a hidden, warned spelling of option ``new`` (the action add_argument returned);
    ``use`` is what the warning recommends (default: ``new``'s name)."""
    parser.add_argument(
        old,
        action=DeprecatedAlias,
        new=use or new.option_strings[0],
        dest=new.dest,
        type=new.type,
        choices=new.choices,
        metavar=new.metavar,
        default=argparse.SUPPRESS,
        help=argparse.SUPPRESS,
    )


def add_command(
    subparsers: argparse._SubParsersAction,
    name: str,
    func: Callable[[argparse.Namespace], Mapping[str, Any]],
    help: str,
    *,
    inputs: Sequence[tuple[str, Sequence[str] | None]] = (),
    outputs: Sequence[tuple[str, Sequence[str] | None]] = (),
    same_kind: Sequence[str] = (),
    hold_warnings: bool = True,
    text: Callable[[Mapping[str, Any]], str] | None = None,
    **kwargs: Any,
) -> argparse.ArgumentParser:
    """Add subcommand ``name`` whose handler ``func(args)`` returns a JSON-able mapping.

    Every subcommand gets ``--json`` (print the mapping as one JSON object on stdout).
    ``inputs`` and ``outputs`` name the arguments (``dest``) that are paths read and written, each
    with None for a file or, for a folder, the file and subfolder names (patterns) it is read
    through or written as. Before the handler runs, :func:`main` refuses an output at or inside
    what an input reads (:func:`translucency._io.check_outputs_apart`) and an output folder that
    lists ``provenance.json`` but holds another command's (``same_kind``: the other subcommands
    that write this kind of folder; :func:`translucency._io.check_output_folder_owner`), and locks
    every output file and such folder against a second writer (:func:`translucency._io.output_lock`);
    a folder without ``provenance.json`` in its names is a cache that several commands share.
    ``hold_warnings=False`` shows third-party warnings at once (a server, which runs until stopped).
    ``text(result)`` is what the command prints without ``--json`` (default: a ``key: value`` line
    per public key).
    """
    parser = subparsers.add_parser(name, help=help, description=help, **kwargs)
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    command = parser.prog.split(" ", 1)[1] if " " in parser.prog else name
    parser.set_defaults(
        func=func,
        _inputs=tuple(inputs),
        _outputs=tuple(outputs),
        _command=command,
        _same_kind=tuple(same_kind),
        _hold_warnings=hold_warnings,
        _text_of=text,
    )
    return parser


def _option(parser_dest: str) -> str:
    return "--" + parser_dest.replace("_", "-")


def _declared(args: argparse.Namespace, attr: str) -> list[tuple[str, Any, Sequence[str] | None]]:
    """``(option, path, names)`` of the declared inputs or outputs that were given."""
    return [
        (_option(dest), getattr(args, dest), names)
        for dest, names in getattr(args, attr, ())
        if getattr(args, dest, None) is not None
    ]


def _check_paths(args: argparse.Namespace) -> list[tuple[str, Any]]:
    """Check the declared paths (see :func:`add_command`); the outputs to lock."""
    outputs = _declared(args, "_outputs")
    check_outputs_apart(_declared(args, "_inputs"), outputs)
    command = getattr(args, "_command", "")
    for option, path, names in outputs:
        if names is not None:
            check_output_folder_owner(option, path, names, command=command, kinds=getattr(args, "_same_kind", ()))
    return [(option, path) for option, path, names in outputs if names is None or "provenance.json" in names]


_PACKAGE_DIR = os.path.dirname(os.path.dirname(os.path.abspath(__file__))) + os.sep


def _is_own_warning(filename: str) -> bool:
    return os.path.abspath(filename).startswith(_PACKAGE_DIR)


@contextlib.contextmanager
def _third_party_warnings_held() -> Iterator[list]:
    """Show the toolkit's own warnings at once but hold those of NumPy, torch, SciPy, ...: a command
    that then fails prints its one ``translucency:`` line alone; one that succeeds shows them at the end."""
    held: list = []
    with warnings.catch_warnings():
        show = warnings.showwarning

        def showwarning(message, category, filename, lineno, file=None, line=None):
            if _is_own_warning(filename):
                show(message, category, filename, lineno, file, line)
            else:
                held.append((message, category, filename, lineno, file, line))

        warnings.showwarning = showwarning
        yield held


def _json_safe(obj: Any) -> Any:
    """``obj`` with NaN and infinities as None (JSON has neither), recursively."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, Mapping):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    try:
        import numpy as np

        if isinstance(obj, np.floating):
            return float(obj) if np.isfinite(obj) else None
        if isinstance(obj, np.ndarray):
            return _json_safe(obj.tolist())
    except ImportError:  # pragma: no cover
        pass
    return obj


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="translucency",
        description="Perception and editing of translucent materials.",
    )
    from translucency import __version__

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


def _print_text(result: Mapping[str, Any], text_of: Callable[[Mapping[str, Any]], str] | None = None) -> None:
    text = text_of(result) if text_of is not None else None
    if text:
        print(text)
        return
    for key, value in result.items():
        if key.startswith("_"):
            continue
        if isinstance(value, (dict, list, tuple)):
            value = json.dumps(value, default=_json_or_str)
        print(f"{key}: {value}")


def main(argv: Sequence[str] | None = None, *, parser: argparse.ArgumentParser | None = None) -> int:
    """Run one command line; its exit status. ``parser``: the command tree (default
    :func:`build_parser`'s; tests hand in one with fake commands added by :func:`add_command`)."""
    try:
        return _main(argv, parser or build_parser())
    except BrokenPipeError:
        # The reader closed stdout early (| head): stop quietly; point stdout at /dev/null so that
        # the interpreter's final flush does not raise again.
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        except (OSError, ValueError, AttributeError):  # no real file descriptor (tests capture stdout)
            pass
        return 0


def _main(argv: Sequence[str] | None, parser: argparse.ArgumentParser) -> int:
    try:
        args = parser.parse_args(argv)
    except _ArgumentError as exc:
        print(f"translucency: {exc}", file=sys.stderr)
        return 1
    func = getattr(args, "func", None)
    if func is None:
        (getattr(args, "_group_parser", None) or parser).print_help(sys.stderr)
        return 2
    try:
        with contextlib.ExitStack() as stack:
            stack.enter_context(sigterm_raises())
            held = stack.enter_context(_third_party_warnings_held()) if getattr(args, "_hold_warnings", True) else []
            for option, path in _check_paths(args):
                stack.enter_context(output_lock(option, path))
            stack.enter_context(recording_command(getattr(args, "_command", "")))
            result = func(args) or {}
        for shown in held:
            warnings.showwarning(*shown)
    except TranslucencyError as exc:
        print(f"translucency: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("translucency: interrupted", file=sys.stderr)
        return 130
    except BaseException:
        # SIGTERM raised inside a library's callback comes out as that library's error (Dr.Jit: RuntimeError)
        if not sigterm_received():
            raise
        print("translucency: terminated (SIGTERM); run the command again to resume", file=sys.stderr)
        return 143
    if getattr(args, "json", False):
        public = {k: v for k, v in result.items() if not k.startswith("_")}
        print(json.dumps(_json_safe(public), default=_json_or_str, allow_nan=False))
    else:
        _print_text(result, getattr(args, "_text_of", None))
    sys.stdout.flush()  # a closed pipe raises here, inside main's handler
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
