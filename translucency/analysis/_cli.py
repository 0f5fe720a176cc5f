"""Subcommands of this area (being built)."""


def register(top, groups) -> None:
    return None
