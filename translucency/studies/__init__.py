"""Studies: 2AFC design, control trials, HIT packing, MTurk and jsPsych export/import, the self-hosted runner and the SQLite session store of the study servers, editing-study protocol and session logs.

The modules load on first use (``translucency._lazy``), so that ``translucency --help`` and
the command-line parsers import none of them.
"""

from .._lazy import lazy_package

# Public modules, in load order (None: the module's __all__).
__getattr__, __dir__ = lazy_package(
    __name__,
    {
        "trials": None,
        "lanza_sessions": None,
        "io": None,
        "design": None,
        "mturk": None,
        "jspsych": None,
        "importer": None,
        "filtering": None,
        "simulate": None,
        "evaluate": None,
        "lagunas_votes": None,
        "embedding": None,
        "learned_metric": None,
        "matching": None,
        "session_store": None,
        "runner_sessions": None,
        "editing": None,
        "psychds": None,
        "jspsych_import": None,
    },
)
