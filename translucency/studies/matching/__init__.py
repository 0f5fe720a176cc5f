"""Matching studies: the metrics ranked on human matches (:mod:`.evaluate`, ``study
evaluate-matching``) and the matches of an editing study's sessions (:mod:`.sessions`, ``study
matching-from-sessions``). Import the modules themselves (or the names from
``translucency.studies``); this package's ``__init__`` loads nothing.
"""
