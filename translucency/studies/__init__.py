"""Studies: 2AFC design, control trials, HIT packing, MTurk export/import, the self-hosted runner, editing-study protocol and session logs."""

__all__: list[str] = []
