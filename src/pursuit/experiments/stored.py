"""Reading back what pursuit stored, for the reports: ``robustness.csv``, ``crossplay.csv``,
a reproduction's per-episode evaluations and its JSON files.

A stored table is validated as it is read, row by row and column by column in file order:
a file that is not as pursuit writes it (not a CSV or not JSON, a column missing, a row cut
short or of the wrong types or values) is a :class:`UsageError` (exit 2) naming the file,
the line, the column, the value and what is allowed, never a traceback from pandas or json,
nor a report built from nonsense.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pursuit.errors import UsageError

#: What ``check(value, row)`` says about a converted value: None when it is allowed, else
#: what is allowed. ``row`` holds the row's columns before this one, converted and checked.
Check = Callable[[Any, Mapping[str, Any]], "str | None"]
#: Each kind of column and its dtype: "int?" allows an empty cell, read as pandas' NA.
DTYPES = {"text": object, "int": "int64", "int?": "Int64", "float": "float64"}
_TYPE = {"int": "an integer", "int?": "an integer or empty", "float": "a number or empty"}


class Table:
    """The columns of one stored table, of which ``kinds`` (text unless named), checked by
    ``checks``; ``writer`` names what writes the file, as the messages say."""

    def __init__(
        self,
        columns: Sequence[str],
        writer: str,
        kinds: Mapping[str, str],
        checks: Mapping[str, Check],
    ) -> None:
        self.columns, self.writer = tuple(columns), writer
        self.kinds = {c: kinds.get(c, "text") for c in self.columns}
        unknown = set(self.kinds.values()) - set(DTYPES)
        if unknown:
            raise ValueError(f"kinds {unknown}: not of {', '.join(DTYPES)}")
        self.checks = dict(checks)

    def read(self, path: str | Path) -> pd.DataFrame:
        """``path`` back as written, every cell converted and checked; else a UsageError."""
        path = Path(path)
        try:
            with open(path, newline="", encoding="utf-8") as f:
                reader = csv.reader(f)
                lines = [(reader.line_num, r) for r in reader if r]
        except (UnicodeDecodeError, csv.Error) as exc:
            raise UsageError(
                f"{path}: unreadable, not a CSV ({type(exc).__name__}: {exc})"
            ) from None
        if not lines:
            raise UsageError(f"{path}: empty (no header; {self.writer} writes one)")
        header = lines[0][1]
        missing = [c for c in self.columns if c not in header]
        if len(missing) == len(self.columns):
            raise UsageError(
                f"{path}: its header ({', '.join(header)}) is not that of the table "
                f"{self.writer} writes ({', '.join(self.columns)})"
            )
        if missing:
            raise UsageError(
                f"{path}: no column {', '.join(map(repr, missing))} (the columns "
                f"{self.writer} writes: {', '.join(self.columns)})"
            )
        at = {c: header.index(c) for c in self.columns}
        data: dict[str, list[Any]] = {c: [] for c in self.columns}
        for line, cells in lines[1:]:
            if len(cells) != len(header):
                what = f"{len(cells)} fields, not the header's {len(header)}"
                raise self._bad(path, line, what)
            row: dict[str, Any] = {}
            for c in self.columns:
                text, kind = cells[at[c]], self.kinds[c]
                value = _convert(text, kind)
                if value is _BAD:
                    raise self._bad(path, line, f"column {c!r}: {text!r} is not {_TYPE[kind]}")
                check = self.checks.get(c)
                allowed = None if check is None else check(value, row)
                if allowed is not None:
                    shown = "empty" if value is pd.NA or text == "" else repr(text)
                    raise self._bad(path, line, f"column {c!r}: {shown} is not {allowed}")
                row[c] = value
            for c in self.columns:
                data[c].append(row[c])
        return pd.DataFrame(
            {c: pd.Series(data[c], dtype=DTYPES[self.kinds[c]]) for c in self.columns}
        )

    def _bad(self, path: Path, line: int, what: str) -> UsageError:
        return UsageError(f"{path}: line {line}: {what} (not as {self.writer} writes it)")


_BAD = object()


def _convert(text: str, kind: str) -> Any:
    """``text`` as a ``kind`` (an empty float is NaN, as pandas writes it), or ``_BAD``."""
    if kind == "text":
        return text
    if text == "":
        return math.nan if kind == "float" else pd.NA if kind == "int?" else _BAD
    try:
        x = float(text)
    except ValueError:
        return _BAD
    if kind == "float":
        return x
    try:
        return int(text)
    except ValueError:  # "3.0": an integer column that passed through floats
        return int(x) if x.is_integer() else _BAD


# ------------------------------------------------------------------ checks
def one_of(allowed: Sequence[str], what: str = "") -> Check:
    says = f"one of {', '.join(allowed)}" + (f" ({what})" if what else "")
    return lambda v, row: None if v in allowed else says


def name(v: Any, row: Mapping[str, Any]) -> str | None:
    return None if v != "" else "a player's name (non-empty)"


def rate(v: Any, row: Mapping[str, Any]) -> str | None:
    return None if 0.0 <= v <= 1.0 else "a rate in [0, 1]"


def finite(v: Any, row: Mapping[str, Any]) -> str | None:
    return None if math.isfinite(v) else "a finite number"


def nonneg(v: Any, row: Mapping[str, Any]) -> str | None:
    return None if math.isfinite(v) and v >= 0.0 else "a finite number >= 0"


def nan_or_nonneg(v: Any, row: Mapping[str, Any]) -> str | None:
    return None if math.isnan(v) or 0.0 <= v < math.inf else "a finite number >= 0 or empty"


def seed(v: Any, row: Mapping[str, Any]) -> str | None:
    return None if v is pd.NA or v >= 0 else "an integer >= 0, or empty for a scripted player"


def positive(v: Any, row: Mapping[str, Any]) -> str | None:
    return None if v >= 1 else "an integer >= 1"


# ------------------------------------------------------------------ other stored files
def read_json(path: str | Path) -> Any:
    """The contents of a JSON file pursuit wrote; one that is no JSON is a UsageError naming
    it (the caller checks the shape)."""
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except ValueError as exc:  # JSONDecodeError and UnicodeDecodeError are ValueErrors
        raise UsageError(f"{path}: unreadable, not JSON ({type(exc).__name__}: {exc})") from None


def numbers(path: str | Path, columns: Sequence[str], writer: str) -> pd.DataFrame:
    """``columns`` of a per-episode CSV (``writer`` wrote it), each numeric (or true/false);
    else a UsageError naming the file, the column and the first value that is not."""
    path = Path(path)
    try:
        df = pd.read_csv(path, float_precision="round_trip")
    except (ValueError, OSError) as exc:  # pandas' ParserError, EmptyDataError, Unicode...
        raise UsageError(f"{path}: unreadable, not a CSV ({type(exc).__name__}: {exc})") from None
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise UsageError(
            f"{path}: no column {', '.join(map(repr, missing))} (not as {writer} writes it)"
        )
    for c in columns:
        col = df[c]
        if pd.api.types.is_bool_dtype(col) or pd.api.types.is_numeric_dtype(col):
            continue
        as_num = pd.to_numeric(col, errors="coerce")
        k = int(np.flatnonzero(as_num.isna() & col.notna())[0])
        raise UsageError(
            f"{path}: line {k + 2}: column {c!r}: {col.iloc[k]!r} is not a number "
            f"(not as {writer} writes it)"
        )
    return df[list(columns)]
