"""Studies: 2AFC design, control trials, HIT packing, MTurk export/import, the self-hosted runner, editing-study protocol and session logs.

The modules load on first use (``translucency._lazy``), so that ``translucency --help`` and
the command-line parsers import none of them.
"""
from .._lazy import lazy_package

# Public modules, in load order (None: the module's __all__).
__getattr__, __dir__ = lazy_package(__name__, {
    "trials": None,
    "lanza_sessions": None,
    "io": None,
    "design": None,
    "mturk": None,
    "importer": None,
    "filtering": None,
    "simulate": None,
    "evaluate": None,
    "lagunas_votes": None,
    "matching": None,
    "editing": None,
    "editing_service": None,
    "psychds": None,
})
