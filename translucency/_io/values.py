"""Checks of values read from requests and files: safe ids, relative paths, finite numbers, CSV tables."""

from __future__ import annotations

import math
import os
import re
from pathlib import Path
from typing import Any, Iterable

from ..errors import InputFileError, TranslucencyError


_SAFE_ID = re.compile(r"^[A-Za-z0-9_.-]+$")


def check_safe_id(value: Any, *, what: str) -> str:
    """``value`` as a string if it is a safe id (``[A-Za-z0-9_.-]``, no ``..``): ids become file
    names (``<material_id>_<lighting>.exr``), so one like ``../../x`` must never reach a path.

    Raises
    ------
    InputFileError
        The id is empty or has another character; ``what`` says where it came from (file, row, column).
    """
    text = str(value)
    if not _SAFE_ID.match(text) or ".." in text:
        raise InputFileError(f"{what} {text!r} is not a valid id: use only letters, digits, '_', '.' and '-' (no '..')")
    return text


def check_inside(root: str | os.PathLike, relative: Any, *, what: str) -> Path:
    """``root / relative`` if ``relative`` is a relative path that stays inside ``root``.

    Raises
    ------
    InputFileError
        An absolute path, a ``..`` part, or an empty value; ``what`` names the file, row and column.
    """
    text = str(relative)
    rel = Path(text)
    if not text.strip() or rel.is_absolute() or any(part == ".." for part in rel.parts) or "\x00" in text:
        raise InputFileError(f"{what} {text!r} must be a relative path inside {root} (no '..', not absolute)")
    return Path(root) / rel


def finite_number(
    name: str, value: Any, *, error: type[TranslucencyError] = InputFileError, parse_text: bool = False
) -> float:
    """``value`` as a finite float: the one check of a number argument from a request or a file.

    Parameters
    ----------
    name : str
        What the value is, as the message names it (``x``, ``event field zoom``).
    value : any
        A JSON number (``True`` and ``False`` are not numbers), or, with ``parse_text``, anything
        ``float()`` takes (a query argument such as ``"0.5"``).
    error : TranslucencyError subclass, default=InputFileError
        What to raise: the caller's area (``EditorError`` gives a 422 in the editor).
    parse_text : bool, default=False
        Parse text; the message then says the text ``is not a number`` (``is not finite``), where
        a JSON value ``must be a number`` (``must be finite``), the wordings the clients know.

    Raises
    ------
    error
        Not a number, or not finite.

    Examples
    --------
    >>> finite_number("x", "0.5", parse_text=True)
    0.5
    >>> finite_number("x", "abc", parse_text=True)
    Traceback (most recent call last):
    ...
    translucency.errors.InputFileError: x='abc' is not a number
    >>> finite_number("x", "0.5")
    Traceback (most recent call last):
    ...
    translucency.errors.InputFileError: x='0.5' must be a number
    >>> finite_number("zoom", float("inf"))
    Traceback (most recent call last):
    ...
    translucency.errors.InputFileError: zoom=inf must be finite
    """
    if parse_text:
        try:
            number = float(value)
        except (TypeError, ValueError):
            raise error(f"{name}={value!r} is not a number") from None
        if not math.isfinite(number):  # text as given; a number (NumPy's too) as a number
            shown = repr(value) if isinstance(value, str) else number
            raise error(f"{name}={shown} is not finite")
        return number
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise error(f"{name}={value!r} must be a number")
    try:
        number = float(value)
    except OverflowError:  # an integer beyond float's range (JSON allows any)
        number = math.inf
    if not math.isfinite(number):
        raise error(f"{name}={str(value)[:40]} must be finite")
    return number


def read_csv_table(path: str | os.PathLike, columns: Iterable[str] = (), *, what: str, strings: bool = False) -> "Any":
    """Read a CSV with a header row and check that it has ``columns`` and at least one row.

    ``strings=True`` reads every cell as text (empty cells stay ``""``) for callers that validate
    types themselves and name the row of a bad value.

    Raises
    ------
    InputFileError
        Missing, unreadable or empty file, or a missing column; the message names ``what`` and the file.
    """
    import pandas as pd

    p = Path(path)
    columns = tuple(columns)
    options = {"dtype": str, "keep_default_na": False} if strings else {}
    try:
        frame = pd.read_csv(p, **options)
    except FileNotFoundError:
        raise InputFileError(f"{what} file {p} not found") from None
    except IsADirectoryError:
        raise InputFileError(f"{what} file {p} is a folder, not a CSV file") from None
    except pd.errors.EmptyDataError:
        raise InputFileError(f"{what} file {p} is empty; it needs a header row and at least one row") from None
    except (OSError, ValueError, pd.errors.ParserError) as exc:
        raise InputFileError(f"{what} file {p} cannot be read as CSV: {exc}") from None
    frame.columns = [str(c).strip() for c in frame.columns]
    missing = [c for c in columns if c not in frame.columns]
    if missing:
        raise InputFileError(f"{what} file {p} lacks column(s) {', '.join(missing)}; it needs {', '.join(columns)}")
    if frame.empty:
        raise InputFileError(f"{what} file {p} has a header but no rows")
    return frame
