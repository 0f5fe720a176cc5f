"""Studies, one subpackage per kind, and what they share.

* :mod:`.triplets`: the paper's 2AFC triplet study: design, control trials, HIT packing, MTurk and
  jsPsych export and import, participant filtering, simulated observers, the metrics' accuracy,
  the self-hosted runner, the Psych-DS export, the human space and the learned metric fitted to
  the crowd's answers;
* :mod:`.matching`: matching studies: the metrics ranked on human matches, and the matches of
  an editing study's sessions;
* :mod:`.editing`: the editing study's protocol, session log and export;
* shared: :mod:`.io` (study files), :mod:`.session_store` (the SQLite store both study servers
  use), :mod:`.trials` and :mod:`.lanza_sessions` (editing-study trials, and the Lanza et al.
  2022 logged sessions read into them).

Every public name is also importable from ``translucency.studies``. The modules load on first use
(``translucency._lazy``), so that ``translucency --help`` and the command-line parsers import none
of them.
"""

from .._lazy import lazy_package

# Public modules, in load order (None: the module's __all__).
__getattr__, __dir__ = lazy_package(
    __name__,
    {
        "trials": None,
        "lanza_sessions": None,
        "io": None,
        "triplets.design": None,
        "triplets.mturk": None,
        "triplets.jspsych": None,
        "triplets.importer": None,
        "triplets.filtering": None,
        "triplets.simulate": None,
        "triplets.evaluate": None,
        "triplets.lagunas_votes": None,
        "triplets.embedding": None,
        "triplets.learned_metric": None,
        "matching.evaluate": None,
        "session_store": None,
        "triplets.runner_sessions": None,
        "editing": None,
        "triplets.psychds": None,
        "triplets.jspsych_import": None,
    },
)
