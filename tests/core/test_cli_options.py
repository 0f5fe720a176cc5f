"""Every option of every subcommand: help text, the metavar convention, distinct names, and the
hidden deprecated spellings (one warning line on stderr)."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import pytest

from translucency import cli

# The convention (docs/command-line.md): an upper-case noun per value; paths say what they are.
METAVAR = re.compile(r"^[A-Z][A-Z0-9_]*(?:[,|][A-Z][A-Z0-9_]*)*$")
PATH_METAVARS = {"DIR", "FILE", "CSV", "PNG", "SQLITE", "TOML", "PATH", "NAME|PATH"}
INT_METAVARS = {"N", "K", "PX", "PORT"}
FLOAT_METAVARS = {"X"}


def _walk(parser: argparse.ArgumentParser, prog: str = "translucency"):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _walk(sub, f"{prog} {name}")
        elif not isinstance(action, (argparse._HelpAction, argparse._VersionAction)):
            yield prog, action


def _options():
    return list(_walk(cli.build_parser()))


def _label(prog, action):
    return f"{prog} {'/'.join(action.option_strings) or action.dest}"


def test_the_walk_sees_every_subcommand():
    progs = {prog for prog, _ in _options()}
    assert {
        "translucency render",
        "translucency study design",
        "translucency manifold invert",
        "translucency serve",
        "translucency report",
        "translucency analyze user-study",
    } <= progs
    assert len(_options()) > 150


def test_every_option_has_help():
    missing = [
        _label(p, a)
        for p, a in _options()
        if not isinstance(a, cli.DeprecatedAlias) and (not a.help or a.help == argparse.SUPPRESS)
    ]
    assert missing == []


def test_metavars_follow_the_convention():
    bad = []
    for prog, action in _options():
        if action.nargs == 0 or isinstance(action, cli.DeprecatedAlias):
            continue  # flags take no value
        metavar = action.metavar
        if metavar is None and isinstance(action.choices, (list, tuple)):
            continue  # argparse shows the choices, {a,b}
        if metavar is None or not METAVAR.match(metavar):
            bad.append(f"{_label(prog, action)}: {metavar!r}")
        elif action.type is Path and metavar not in PATH_METAVARS:
            bad.append(f"{_label(prog, action)}: path {metavar!r}")
        elif action.type is int and metavar not in INT_METAVARS:
            bad.append(f"{_label(prog, action)}: int {metavar!r}")
        elif action.type is float and metavar not in FLOAT_METAVARS:
            bad.append(f"{_label(prog, action)}: float {metavar!r}")
    assert bad == []


def test_one_option_name_one_kind_of_value():
    # --materials is a materials CSV (render); the id list and the count have names of their own.
    kinds: dict[str, set] = {}
    for _prog, action in _options():
        if not isinstance(action, cli.DeprecatedAlias):
            for opt in action.option_strings:
                kinds.setdefault(opt, set()).add((action.type, action.metavar))
    assert kinds["--materials"] == {(Path, "CSV")}
    assert "--material-ids" in kinds and "--count" in kinds


def test_deferred_choices_are_checked_and_listed(capsys):
    assert cli.main(["distances", "--stimuli", "x", "--metric", "nope", "--out", "y.csv"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "invalid choice: 'nope'" in err and "cubic_root" in err
    with pytest.raises(SystemExit):
        cli.main(["distances", "--help"])
    assert "image distance: cubic_root" in capsys.readouterr().out


@pytest.mark.parametrize(
    "argv, old, new, dest, value",
    [
        (
            ["study", "design", "--stimuli", "s", "--out", "o", "--materials", "a,b"],
            "--materials",
            "--material-ids",
            "material_ids",
            "a,b",
        ),
        (["report", "--materials", "7"], "--materials", "--count", "materials", 7),
    ],
)
def test_old_spelling_works_with_one_warning_line(argv, old, new, dest, value, capsys):
    args = cli.build_parser().parse_args(argv)
    assert getattr(args, dest) == value
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("translucency: warning:") and old in err and new in err
    parser = cli.build_parser()  # the old spelling is hidden from --help
    for name in argv[:2] if argv[0] in cli._GROUPS else argv[:1]:
        parser = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices[name]
    assert f"{old} " not in parser.format_help() and new in parser.format_help()


# (argv, the library function's module and name, its parameters that the absent options leave alone)
_LIBRARY_DEFAULTS = [
    (
        ["study", "simulate", "--study", "s", "--out", "o.csv"],
        "translucency.studies.triplets.simulate",
        "simulate_study",
        ("metric", "participants", "random_fraction", "slope", "lapse", "seed", "answer_format"),
    ),
    (
        ["study", "evaluate-matching", "d", "--metric", "cubic_root"],
        "translucency.studies.matching.evaluate",
        "evaluate_matching_study",
        ("format", "downsample", "n_boot", "confidence", "seed"),
    ),
    (
        ["study", "matching-from-sessions", "--trials", "t.csv", "--out", "o"],
        "translucency.studies.matching.sessions",
        "matching_from_sessions",
        ("axis", "steps", "geometry", "resolution", "spp", "seed"),
    ),
    (
        ["study", "embed", "--dims", "2", "--out", "o"],
        "translucency.studies.triplets.embedding",
        "embed",
        ("method", "format", "seed", "n_init"),
    ),
    (
        ["study", "learn-metric", "--out", "o"],
        "translucency.studies.triplets.learned_metric",
        "learn_metric",
        ("format", "seed", "l2", "n_boot", "net"),
    ),
    (
        ["study", "accuracy", "--votes", "v.csv", "--images", "i", "--metric", "cubic_root"],
        "translucency.studies.triplets.evaluate",
        "study_accuracy",
        ("bootstrap:n_boot", "confidence", "seed"),  # --bootstrap is the handler's n_boot
    ),
    (
        ["manifold", "build", "--stimuli", "s", "--out", "o"],
        "translucency.manifold.build",
        "build_manifold",
        ("metric", "n_neighbors", "blend"),
    ),
    (["manifold", "compare", "a", "b"], "translucency.manifold.checks", "compare_manifolds", ("permutations", "seed")),
    (
        ["manifold", "grid", "--manifold", "m", "--size", "3"],
        "translucency.manifold.grid",
        "compute_grid",
        ("method", "recipe", "seed"),
    ),
    (
        ["manifold", "invert", "--manifold", "m", "--x", "0", "--y", "0"],
        "translucency.manifold.grid",
        "invert_manifold_point",
        ("recipe", "seed"),
    ),
]


@pytest.mark.parametrize("argv, module, name, params", _LIBRARY_DEFAULTS, ids=lambda v: getattr(v, "__name__", None))
def test_an_absent_option_leaves_the_library_default(argv, module, name, params):
    # the parser keeps no copy of these defaults: an absent option parses to None, so the
    # handler's given(...) passes nothing and the library function's own default applies
    # (parsed, not run: no library function is patched)
    import importlib
    import inspect

    library = importlib.import_module(module)
    defaults = inspect.signature(getattr(library, name)).parameters
    args = cli.build_parser().parse_args(argv)
    dests = {p.partition(":")[2] or p: p.partition(":")[0] for p in params}  # library name -> option's dest
    params = tuple(dests)
    passed = {p: v for p, v in zip(params, (getattr(args, dests[p]) for p in params)) if v is not None}
    assert all(hasattr(args, dest) for dest in dests.values())
    assert all(defaults[p].default is not inspect.Parameter.empty for p in params)
    assert {p: passed.get(p, defaults[p].default) for p in params} == {p: defaults[p].default for p in params}
    assert passed == {}  # not even a copy equal to the library's


def test_design_spec_defaults_apply_when_the_options_are_absent():
    import dataclasses

    from translucency.studies.triplets import design

    fields = {f.name for f in dataclasses.fields(design.DesignSpec)}
    args = cli.build_parser().parse_args(["study", "design", "--stimuli", "s", "--out", "o"])
    # the handler builds DesignSpec(**given(args, *fields)): with no option given, the library's spec
    assert design.DesignSpec(**cli.given(args, *fields)) == design.DesignSpec()
    assert fields == {
        "answers_per_triplet",
        "hit_size",
        "controls_per_hit",
        "seed",
        "image_display",
    }


def test_help_reads_the_library_defaults(capsys):
    # the values in the help texts are the library's, read from its light defaults modules
    from translucency.studies.matching import sessions
    from translucency.studies.triplets.simulate import simulate_study

    for argv, function, param, shown in [
        (["study", "simulate"], simulate_study, "participants", "default {}"),
        (["study", "matching-from-sessions"], sessions.matching_from_sessions, "steps", "default {}"),
    ]:
        with pytest.raises(SystemExit):
            cli.main([*argv, "--help"])
        value = inspect_default(function, param)
        assert shown.format(value) in capsys.readouterr().out


def inspect_default(function, param):
    import inspect

    return inspect.signature(function).parameters[param].default
