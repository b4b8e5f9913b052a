"""CSV files read by their lines: found by their newlines, a header told by its column names,
and only the lines asked for parsed, by pyarrow's CSV reader; errors name file, line and column.
A file is memory-mapped, not read: the lines that are not parsed are only scanned for their
newline, never copied.

    lines = read_lines(path)                                 # no line parsed yet
    table = parse_lines(lines, range(0, len(lines), 8), {0: "timestamp", 1: "range r_0"})
    t, ranges = parse_lines_split(lines, range(0, len(lines), 8), {0: "timestamp"}, head=1)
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

from svae_lab.data.runlog import RunLogError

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
    that is not a number is an error wherever it is. Every line must have as many cells as the
    first.

    The cells of all lines are parsed as one column of numbers (each comma becomes a line
    break), which is several times faster for pyarrow than a table of a thousand columns. The
    lines are joined by an empty line, which pyarrow reads as a null after every line: nulls
    there and nowhere else prove that every line has as many cells as the first and that none
    is empty, without counting commas line by line. Only lines that fail this are searched one
    by one for the error to report.
    """
    spans, n_columns, data = _spans(lines, indices, columns)
    table, error = _parse_block([data[a:b] for a, b in spans], n_columns, [pa.float64()])
    if table is None:
        _raise_bad_line(lines, indices, columns, n_columns, error)
    return table


def parse_lines_split(
    lines: CsvLines, indices: range, columns: dict[int, str], head: int
) -> tuple[np.ndarray, np.ndarray]:
    """`parse_lines` in two tables: the float64 (lines, head) table of each line's first `head`
    cells, and the table of the others, int32 if every one of them is an integer (the authors'
    millimetres; parsed faster, and the same values float64 would hold), else float64."""
    spans, n_columns, data = _spans(lines, indices, columns)
    cuts = [a - 1 for a, _ in spans]
    find = lines.data.find
    for _ in range(head):  # the comma that ends the head of each line
        cuts = [find(b",", cut + 1, b) for cut, (_, b) in zip(cuts, spans)]
    if -1 in cuts:  # a line of fewer cells than the head
        _raise_bad_line(lines, indices, columns, n_columns, "")
    first, error = _parse_block(
        [data[a:cut] for (a, _), cut in zip(spans, cuts)], head, [pa.float64()]
    )
    rest, rest_error = _parse_block(
        [data[cut + 1 : b] for (_, b), cut in zip(spans, cuts)],
        n_columns - head,
        [pa.int32(), pa.float64()],
    )
    if first is None or rest is None:
        _raise_bad_line(lines, indices, columns, n_columns, error or rest_error)
    return first, rest


def _spans(
    lines: CsvLines, indices: range, columns: dict[int, str]
) -> tuple[list[tuple[int, int]], int, memoryview]:
    """The (start, end) byte span of each line at `indices`, the first line's cell count, and
    the file's bytes as a memoryview (slices of it are joined without a copy each); an error if
    the first line lacks a used column."""
    starts = lines.starts
    n_columns = lines.line(indices[0]).count(b",") + 1
    missing = [k for k in columns if k >= n_columns]
    if missing:
        raise RunLogError(
            f"{lines.path}: line {lines.line_number(indices[0])}: {n_columns} columns, "
            f"expected column {missing[0]} ({columns[missing[0]]})"
        )
    spans = [(starts[index], starts[index + 1] - 1) for index in indices]
    return spans, n_columns, memoryview(lines.data)


def _parse_block(
    chunks: list, width: int, kinds: list[pa.DataType]
) -> tuple[np.ndarray | None, str]:
    """The (lines, width) table of `chunks` (lines of `width` numbers each), parsed as the
    first of `kinds` that reads every cell; (None, why) if the lines are not such a table."""
    text = (b"\n\n".join(chunks) + b"\n\n").translate(_COMMA_TO_NEWLINE)
    error = ""
    for kind in kinds:
        try:
            cells = pa_csv.read_csv(
                pa.py_buffer(text),
                read_options=pa_csv.ReadOptions(
                    column_names=["cell"], block_size=1 << 26, use_threads=False
                ),
                parse_options=pa_csv.ParseOptions(quote_char=False, ignore_empty_lines=False),
                convert_options=pa_csv.ConvertOptions(
                    column_types={"cell": kind}, null_values=[""], strings_can_be_null=False
                ),
            ).column(0)
        except pa.ArrowInvalid as invalid:
            error = str(invalid)
            continue
        return _rows(cells.combine_chunks(), len(chunks), width), ""
    return None, error


def _rows(cells: pa.Array, n_lines: int, width: int) -> np.ndarray | None:
    """`cells` as (n_lines, width) if it is `width` values and a null, `n_lines` times."""
    if len(cells) != n_lines * (width + 1) or cells.null_count != n_lines:
        return None
    ends = np.arange(width, len(cells), width + 1) + cells.offset  # where the nulls must be
    validity = np.frombuffer(cells.buffers()[0], np.uint8)
    if ((validity[ends >> 3] >> (ends & 7)) & 1).any():
        return None
    dtype = np.dtype(cells.type.to_pandas_dtype())
    values = np.frombuffer(
        cells.buffers()[1], dtype, count=len(cells), offset=cells.offset * dtype.itemsize
    )
    return values.reshape(n_lines, width + 1)[:, :width]


def _raise_bad_line(
    lines: CsvLines, indices: range, columns: dict[int, str], n_columns: int, error: str
) -> None:
    """Raise the error of the first line among `indices` that does not parse."""
    for index in indices:
        if (n_cells := lines.line(index).count(b",") + 1) != n_columns:
            empty = " (an empty line)" if not lines.text(index).strip() else ""
            raise RunLogError(
                f"{lines.path}: line {lines.line_number(index)}: {n_cells} columns, "
                f"the lines before have {n_columns}{empty}"
            )
    _raise_first_bad_cell(lines, indices, columns)
    raise RunLogError(f"{lines.path}: not a table of numbers ({error or 'unexpected layout'})")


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
