"""CSV files read by their lines: found by their newlines, a header told by its column names,
and only the lines asked for parsed, by pyarrow's CSV reader; errors name file, line and column.
A file is memory-mapped, not read: the lines that are not parsed are only scanned for their
newline, never copied.

    lines = read_lines(path)                                 # no line parsed yet
    table = parse_lines(lines, range(0, len(lines), 8), {0: "timestamp", 1: "range r_0"})
"""

from __future__ import annotations

import mmap
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pa_csv

from svae_lab.data.runlog import RunLogError, numeric_array

_COLUMN_NAME = re.compile(r'\s*"?[A-Za-z_][\w .:/()\[\]-]*"?\s*')
_COMMA_TO_NEWLINE = bytes.maketrans(b",", b"\n")  # `translate` is faster than `replace` here


@dataclass
class CsvLines:
    """The data lines of one CSV file, located by their newlines and not parsed."""

    path: Path
    data: bytes | mmap.mmap
    starts: list[int]  # offset of each data line, then one past the end of the last
    first_line: int  # line number (1-based) of the first data line: 2 after a header

    def __len__(self) -> int:
        return len(self.starts) - 1

    def line_number(self, index: int) -> int:
        return self.first_line + index

    def line(self, index: int) -> bytes:
        """Data line `index`, without its newline."""
        return self.data[self.starts[index] : self.starts[index + 1] - 1]

    def text(self, index: int) -> str:
        return self.line(index).decode(errors="replace")


def read_lines(path: Path) -> CsvLines:
    """Find the lines of `path` (trailing blank lines are none); skip a header of column names."""
    with path.open("rb") as file:
        empty = os.fstat(file.fileno()).st_size == 0  # which mmap refuses
        data = b"" if empty else mmap.mmap(file.fileno(), 0, access=mmap.ACCESS_READ)
    end = len(data)
    while end and data[end - 1] in b" \t\r\n":
        end -= 1
    if end == 0:
        raise RunLogError(f"{path}: no data lines")
    starts = [0]
    find = data.find
    position = find(b"\n", 0, end)
    while position != -1:
        starts.append(position + 1)
        position = find(b"\n", position + 1, end)
    starts.append(end + 1)  # as if the last line ended in a newline
    lines = CsvLines(path, data, starts, first_line=1)
    cells = lines.text(0).split(",")
    if all(_COLUMN_NAME.fullmatch(cell) for cell in cells):
        lines.starts, lines.first_line = starts[1:], 2
        if not len(lines):
            raise RunLogError(f"{path}: a header line and no data lines")
    return lines


def parse_lines(lines: CsvLines, indices: range, columns: dict[int, str]) -> np.ndarray:
    """Parse the lines at `indices` into a (lines, cells) float64 table.

    `columns` names the cells that are used (index → field name), for the messages; a cell
    that is not a number is an error wherever it is.

    Every line must have as many cells as the first. The cells of all lines are parsed as one
    column of numbers (each comma becomes a line break), which is several times faster for
    pyarrow than a table of a thousand columns.
    """
    chunks = [lines.line(index) for index in indices]
    n_columns = chunks[0].count(b",") + 1
    missing = [k for k in columns if k >= n_columns]
    if missing:
        raise RunLogError(
            f"{lines.path}: line {lines.line_number(indices[0])}: {n_columns} columns, "
            f"expected column {missing[0]} ({columns[missing[0]]})"
        )
    for index, chunk in zip(indices, chunks):
        if (n_cells := chunk.count(b",") + 1) != n_columns:
            empty = " (an empty line)" if not lines.text(index).strip() else ""
            raise RunLogError(
                f"{lines.path}: line {lines.line_number(index)}: {n_cells} columns, "
                f"the lines before have {n_columns}{empty}"
            )
    try:
        cells = pa_csv.read_csv(
            pa.py_buffer((b"\n".join(chunks) + b"\n").translate(_COMMA_TO_NEWLINE)),
            read_options=pa_csv.ReadOptions(column_names=["cell"], block_size=1 << 26),
            parse_options=pa_csv.ParseOptions(quote_char=False, ignore_empty_lines=False),
            convert_options=pa_csv.ConvertOptions(
                column_types={"cell": pa.float64()}, null_values=[""], strings_can_be_null=False
            ),
        ).column(0)
    except pa.ArrowInvalid as error:
        _raise_first_bad_cell(lines, indices, columns)
        raise RunLogError(f"{lines.path}: {error}") from None
    if cells.null_count:
        cell = int(np.flatnonzero(cells.is_null().to_numpy(zero_copy_only=False))[0])
        _raise_first_bad_cell(lines, [indices[cell // n_columns]], columns)
    return numeric_array(cells).reshape(len(indices), n_columns)


def _raise_first_bad_cell(lines: CsvLines, indices, columns: dict[int, str]) -> None:
    """Raise an error naming the first cell among `indices` that is not a number."""
    for index in indices:
        for column, cell in enumerate(lines.text(index).split(",")):
            try:
                float(cell)
            except ValueError:
                field = columns.get(column, "unused")
                raise RunLogError(
                    f"{lines.path}: line {lines.line_number(index)}, column {column} ({field}): "
                    f"{cell!r} is not a number"
                ) from None
