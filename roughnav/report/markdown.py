"""The one Markdown table builder every report, index and diagnosis writes its tables with."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import pandas as pd


def pipe_table(columns: Iterable[Any], rows: Iterable[Iterable[Any]]) -> str:
    """A Markdown (pipe) table: a header, its rule and a line per row, newline-terminated."""
    columns = [str(c) for c in columns]
    lines = ["| " + " | ".join(columns) + " |", "|" + " --- |" * len(columns)]
    lines += ["| " + " | ".join(str(v) for v in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def markdown_frame(frame: pd.DataFrame) -> str:
    """A DataFrame as a Markdown table (no index)."""
    return pipe_table(frame.columns, frame.itertuples(index=False))
