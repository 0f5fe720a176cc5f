"""Studies: 2AFC design, control trials, HIT packing, MTurk export/import, the self-hosted runner, editing-study protocol and session logs."""

__all__: list[str] = []

# The user-study trials table (DESIGN.md) and the lanza2021 session importer.
from .trials import *  # noqa: F401,F403,E402
from .trials import __all__ as _trials_all  # noqa: E402
from .lanza2021 import *  # noqa: F401,F403,E402
from .lanza2021 import __all__ as _lanza2021_all  # noqa: E402

__all__ += [*_trials_all, *_lanza2021_all]
