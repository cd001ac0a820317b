"""Splitting a rig export into preamble, header and data cells: CSV, TSV, semicolons, whitespace.

The delimiter is guessed from the data lines: tab, then semicolon, then comma, then whitespace.
With tabs, semicolons or whitespace, commas inside cells are decimal commas (``0,125``). Lines
starting with ``#``, ``%`` or ``//`` are comments. The data block starts at the first line whose
cells are mostly numbers (or ISO timestamps); the line just above it with as many cells is the
header, and a line of units between the two (``s;mm;N``) is read as the units row.

Two parsers share that layout detection. :func:`parse_table` (the careful one) splits every line
in Python and handles every layout above. :func:`fast_table` reads the data block of the common
layouts (comma, semicolon or tab, decimal point, ASCII data lines without comments) with pandas'
C parser, after reading only the head and the tail of the file; it returns ``None`` wherever it
could not give the careful parser's answer, and its table raises :class:`NeedsCarefulParser` when
a value or a line number is asked for that only the careful parser reports exactly.
"""

from __future__ import annotations

import csv
import re
import warnings
from dataclasses import dataclass, field
from datetime import datetime
from itertools import islice
from pathlib import Path

import numpy as np

from shockid.core.errors import InputError
from shockid.rigdata.columns import looks_like_unit

COMMENT_PREFIXES = ("#", "%", "//")
_NUMBER = re.compile(r"^[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?$")
_TIMESTAMP = re.compile(r"^\d{4}-\d{2}-\d{2}[T ]\d{2}:\d{2}(?::\d{2}(?:[.,]\d+)?)?(?:Z|[+-]\d{2}:?\d{2})?$")
_SPACED_TIMESTAMP = re.compile(r"(\d{4}-\d{2}-\d{2}) (\d{2}:\d{2})")
MAX_HEADER_SEARCH = 200  # lines scanned for the start of the data block
DELIMITER_SAMPLE = 20  # last data lines the delimiter is guessed from
FAST_DELIMITERS = (",", ";", "\t")
HEAD_BYTES = 1 << 16  # the fast path reads this much of the start and of the end of a file
CHECK_BYTES = 1 << 20  # chunk of the data block checked at a time
_CLEAN_BYTES = bytes([9, 10, 13]) + bytes(range(32, 127))  # all a fast-path data block may hold
_CONTROL_BYTES = bytes(b for b in range(32) if b not in (9, 10, 12, 13))  # in a text file, a sign of binary
_OTHER_LINE_BREAKS = "\x0b\x0c\x1c\x1d\x1e\x85\u2028\u2029"  # str.splitlines breaks pandas does not know
_LINE_BREAK = re.compile(rb"\r\n|\r|\n")


class NeedsCarefulParser(Exception):
    """Raised by a :class:`FastTable` for what only the careful parser answers exactly."""


@dataclass
class RigTable:
    """The cells of a rig file as text, with the line number (1-based) of every data row."""

    path: Path
    delimiter: str  # "\t", ";", ",", or " " for runs of whitespace
    decimal_comma: bool
    labels: list[str] | None
    units_row: list[str] | None
    rows: list[list[str]]
    line_numbers: list[int]
    comments: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)  # what the reader left out, for the warnings

    @property
    def n_fields(self) -> int:
        return len(self.rows[0])

    def where(self, row: int, column: int) -> str:
        """``'file, line 12, column 3 ('Force [N]')'`` for messages."""
        label = f" ('{self.labels[column].strip()}')" if self.labels else ""
        return f"{self.path}, line {self.line_numbers[row]}, column {column}{label}"

    def numbers(self, column: int) -> np.ndarray:
        """The cells of ``column`` as finite floats; the first bad cell raises :class:`InputError`."""
        raw = [row[column].strip() for row in self.rows]
        cells = [c.replace(",", ".") for c in raw] if self.decimal_comma else raw
        try:
            values = np.array(cells, dtype=float)
        except ValueError:
            for i, cell in enumerate(cells):
                if not _NUMBER.match(cell):
                    found = f"'{raw[i]}'" if raw[i] else "an empty cell"
                    raise InputError(f"{self.where(i, column)}: expected a number, found {found}") from None
            values = np.array([float(c) for c in cells])
        finite = np.isfinite(values)
        if not np.all(finite):
            bad = int(np.flatnonzero(~finite)[0])
            raise InputError(f"{self.where(bad, column)}: expected a finite number, found '{raw[bad]}'")
        return values

    def timestamps(self, column: int) -> np.ndarray:
        """ISO timestamps of ``column`` as seconds since the first one."""
        stamps = []
        for i, row in enumerate(self.rows):
            cell = row[column].strip()
            try:
                if not _TIMESTAMP.match(cell):
                    raise ValueError(cell)
                stamps.append(datetime.fromisoformat(cell.replace("Z", "+00:00")))
            except ValueError:
                raise InputError(f"{self.where(i, column)}: expected an ISO timestamp like "
                                 f"'2025-11-14 20:07:10.531160', found '{cell}'") from None
        try:
            return np.array([(s - stamps[0]).total_seconds() for s in stamps])
        except TypeError:
            raise InputError(f"{self.path}, column {column}: timestamps mix time zones and naive times") from None

    def is_timestamp_column(self, column: int) -> bool:
        return bool(_TIMESTAMP.match(self.rows[0][column].strip()))


@dataclass
class FastTable:
    """The data block of a rig file as parsed by pandas' C engine: one column per field, numbers or text.

    Same layout attributes as :class:`RigTable`; no line numbers (they raise :class:`NeedsCarefulParser`).
    """

    path: Path
    delimiter: str
    decimal_comma: bool
    labels: list[str] | None
    units_row: list[str] | None
    first_row: list[str]  # cells of the first data line, as text
    frame: object = field(repr=False)  # pandas.DataFrame, columns 0 .. n_fields - 1
    comments: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    @property
    def n_fields(self) -> int:
        return len(self.first_row)

    @property
    def line_numbers(self) -> list[int]:
        raise NeedsCarefulParser("line numbers")

    def where(self, row: int, column: int) -> str:
        raise NeedsCarefulParser(f"the line of row {row}")

    def numbers(self, column: int) -> np.ndarray:
        """The cells of ``column`` as finite floats; anything else needs the careful parser's message."""
        values = self.frame[column]
        if values.dtype.kind not in "iuf":
            raise NeedsCarefulParser(f"column {column} is not all numbers")
        numbers = values.to_numpy(dtype=float)
        if not np.all(np.isfinite(numbers)):
            raise NeedsCarefulParser(f"column {column} has a non-finite number")
        return numbers

    def timestamps(self, column: int) -> np.ndarray:
        raise NeedsCarefulParser("timestamps")

    def is_timestamp_column(self, column: int) -> bool:
        return bool(_TIMESTAMP.match(self.first_row[column].strip()))


@dataclass(frozen=True)
class _Layout:
    """Where the data block starts and what the lines above it say."""

    delimiter: str
    decimal_comma: bool
    start: int  # index of the first data line among the non-blank, non-comment lines
    first_row: list[str]
    labels: list[str] | None
    units_row: list[str] | None
    preamble: list[str]  # the non-comment lines above the data block
    notes: list[str]


def _looks_binary(head: bytes) -> bool:
    controls = len(head) - len(head.translate(None, _CONTROL_BYTES))
    return b"\x00" in head or controls > len(head) / 100


def _decode(data: bytes) -> tuple[str, str]:
    """``(text, encoding)``: UTF-8 (with or without a byte-order mark), else Windows-1252, else Latin-1."""
    for encoding in ("utf-8-sig", "cp1252"):
        try:
            return data.decode(encoding), encoding
        except UnicodeDecodeError:
            continue
    return data.decode("latin-1"), "latin-1"


def read_text(path: Path) -> str:
    """The text of ``path``; binary or empty files raise :class:`InputError`."""
    try:
        data = path.read_bytes()
    except IsADirectoryError:
        raise InputError(f"{path}: is a folder, expected a rig file") from None
    except OSError as err:
        raise InputError(f"{path}: cannot read the file ({err.strerror or err})") from None
    if not data.strip():
        raise InputError(f"{path}: the file is empty, expected a rig export (CSV/TSV/text columns)")
    if data[:2] in (b"\xff\xfe", b"\xfe\xff"):  # UTF-16 with a byte-order mark ("Unicode text" exports)
        try:
            data = data.decode("utf-16").encode("utf-8")
        except UnicodeDecodeError:
            pass  # not UTF-16 after all: judged as bytes below
    if _looks_binary(data[:8192]):
        raise InputError(f"{path}: looks like a binary file, expected a text export (CSV, TSV or columns "
                         "separated by spaces); export the rig data as text")
    return _decode(data)[0]


def _split(line: str, delimiter: str) -> list[str]:
    if delimiter == " ":
        return _SPACED_TIMESTAMP.sub(r"\1T\2", line).split()
    cells = [c.strip().strip('"').strip("'").strip() for c in line.split(delimiter)]
    if len(cells) > 1 and cells[-1] == "":
        cells.pop()  # a trailing delimiter
    return cells


def _guess_delimiter(lines: list[str]) -> tuple[str, bool]:
    sample = lines[-DELIMITER_SAMPLE:]
    for delimiter in ("\t", ";", ","):
        if all(delimiter in line for line in sample):
            decimal_comma = delimiter != "," and any("," in line for line in sample)
            return delimiter, decimal_comma
    return " ", any(re.search(r"\d,\d", line) for line in sample)


def _is_data(cells: list[str], decimal_comma: bool) -> bool:
    def numeric(cell: str) -> bool:
        cell = cell.replace(",", ".") if decimal_comma else cell
        return bool(_NUMBER.match(cell) or _TIMESTAMP.match(cell))

    return sum(numeric(c) for c in cells) > len(cells) / 2


def _classify(lines: list[str], limit: int | None = None) -> tuple[list[tuple[int, str]], list[tuple[int, str]]]:
    """Non-blank lines as ``(line number, stripped text)``: the data or header lines, and the comments
    (up to the ``limit``-th data or header line)."""
    numbered, comments = [], []
    for number, raw in enumerate(lines, start=1):
        line = raw.strip()
        if line:
            (comments if line.startswith(COMMENT_PREFIXES) else numbered).append((number, line))
            if len(numbered) == limit:
                break
    return numbered, comments


def _layout(path: Path, numbered: list[tuple[int, str]], sample: list[str]) -> _Layout:
    """Delimiter (from the ``sample`` of last data lines), start of the data block and header."""
    delimiter, decimal_comma = _guess_delimiter(sample)
    split = []  # the lines up to the first data line, split
    for number, line in numbered[:MAX_HEADER_SEARCH]:
        split.append((number, _split(line, delimiter)))
        if _is_data(split[-1][1], decimal_comma):
            break
    else:
        raise InputError(f"{path}: found no lines of numbers in the first {len(split)} "
                         "lines, expected rows of time, displacement and force values")
    start = len(split) - 1
    first_row = split[start][1]
    labels, units_row = _header([line for _, line in numbered[:start]], delimiter, len(first_row))
    notes = []
    if labels is None and start > 0 and len(split[start - 1][1]) > 1:
        number, cells = split[start - 1]
        notes.append(f"line {number} looks like a header but has {len(cells)} cells and the data "
                     f"{len(first_row)}: not read as the header (columns taken by position)")
    return _Layout(delimiter, decimal_comma, start, first_row, labels, units_row,
                   [line for _, line in numbered[:start]], notes)


def parse_table(path: Path) -> RigTable:
    """Read ``path`` into a :class:`RigTable`; raises :class:`InputError` naming line and column."""
    numbered, comments = _classify(read_text(path).splitlines())
    if not numbered:
        raise InputError(f"{path}: no data lines (only comments or blank lines)")
    layout = _layout(path, numbered, [line for _, line in numbered[-DELIMITER_SAMPLE:]])
    n_fields, first_number = len(layout.first_row), numbered[layout.start][0]
    rows, line_numbers = [], []
    for number, line in numbered[layout.start:]:
        cells = _split(line, layout.delimiter)
        if len(cells) != n_fields:
            raise InputError(f"{path}, line {number}: expected {n_fields} cells like the first data line "
                             f"(line {first_number}), found {len(cells)}")
        rows.append(cells)
        line_numbers.append(number)
    return RigTable(path, layout.delimiter, layout.decimal_comma, layout.labels, layout.units_row, rows,
                    line_numbers, [line for _, line in comments] + layout.preamble, layout.notes)


def _header(before: list[str], delimiter: str, n_fields: int) -> tuple[list[str] | None, list[str] | None]:
    """The labels (and a units row under them) just above the data, if they have ``n_fields`` cells."""
    candidates = [cells for cells in (_split_header_line(line, delimiter, n_fields) for line in before[-2:])
                  if cells is not None]
    if not candidates:
        return None, None
    if len(candidates) == 2 and all(looks_like_unit(cell) for cell in candidates[1]):
        return candidates[0], candidates[1]
    return candidates[-1], None


def _split_header_line(line: str, delimiter: str, n_fields: int) -> list[str] | None:
    """Header cells; with whitespace delimiters ``Time [s]  Force [N]`` keeps each unit with its name."""
    cells = _split(line, delimiter)
    if len(cells) != n_fields and delimiter == " ":
        cells = re.split(r"\s{2,}", line.strip())
        if len(cells) != n_fields:
            cells = re.sub(r"\s+([\[(])", r"\1", line.strip()).split()
    return cells if len(cells) == n_fields else None


# --- the fast path ---------------------------------------------------------------------------
def fast_table(path: Path) -> FastTable | None:
    """The table of ``path`` read by pandas' C parser, or ``None`` where the careful parser must decide.

    ``None`` for: files it cannot open, empty, binary or UTF-16 files, whitespace delimiters, decimal
    commas, a head (preamble and header) that does not fit in the first 64 KB, non-ASCII or control
    characters in the data lines, comment lines among them, missing or extra cells, and anything
    pandas does not parse.
    """
    try:
        with open(path, "rb") as handle:
            head = handle.read(HEAD_BYTES)
            size = handle.seek(0, 2)
            handle.seek(max(size - HEAD_BYTES, 0))
            tail = handle.read()
    except OSError:
        return None
    found = _fast_layout(path, head, tail, size)
    if found is None:
        return None
    layout, comments, offset, width = found
    if not _clean_data(path, offset):
        return None
    frame = _read_frame(path, offset, layout.delimiter, width, len(layout.first_row))
    if frame is None:
        return None
    return FastTable(path, layout.delimiter, False, layout.labels, layout.units_row, layout.first_row, frame,
                     comments + layout.preamble, layout.notes)


def _fast_layout(path: Path, head: bytes, tail: bytes, size: int):
    """``(layout, comments above the data, byte offset of the data block, cells per data line for
    pandas)`` from the first and last 64 KB, or ``None`` if they do not settle the layout."""
    if not head.strip() or head[:2] in (b"\xff\xfe", b"\xfe\xff") or _looks_binary(head[:8192]):
        return None
    if size > len(head):  # complete lines only
        head = head[:max(head.rfind(b"\n"), head.rfind(b"\r")) + 1]
    text, encoding = _decode(head)
    if any(c in text for c in _OTHER_LINE_BREAKS):
        return None
    lines = text.splitlines()
    numbered, comments = _classify(lines, MAX_HEADER_SEARCH)  # all that the layout looks at
    sample = _tail_sample(tail, size <= len(tail), encoding)
    if not numbered or sample is None:
        return None
    try:
        layout = _layout(path, numbered, sample)
    except InputError:
        return None
    if layout.delimiter not in FAST_DELIMITERS or layout.decimal_comma:
        return None
    number = numbered[layout.start][0]
    width = _pandas_width(lines[number - 1], layout.delimiter, len(layout.first_row))
    if width is None:
        return None
    offset = _line_offset(head, number)
    return layout, [line for n, line in comments if n < number], offset, width


def _line_offset(text: bytes, number: int) -> int:
    """Byte offset of line ``number`` (1-based) in ``text``."""
    breaks = _LINE_BREAK.finditer(text)
    return 0 if number == 1 else next(islice(breaks, number - 2, None)).end()


def _tail_sample(tail: bytes, from_start: bool, encoding: str) -> list[str] | None:
    """The last data lines of the file (as the careful parser picks them), from its last 64 KB."""
    if not from_start:
        cut = _LINE_BREAK.search(tail)
        if cut is None:
            return None
        tail = tail[cut.end():]
    try:
        lines = tail.decode(encoding).splitlines()
    except UnicodeDecodeError:
        return None
    sample = []
    for raw in reversed(lines):
        line = raw.strip()
        if line and not line.startswith(COMMENT_PREFIXES):
            sample.append(line)
            if len(sample) == DELIMITER_SAMPLE:
                break
    if len(sample) < DELIMITER_SAMPLE and not from_start:
        return None
    return sample[::-1]


def _pandas_width(raw: str, delimiter: str, n_fields: int) -> int | None:
    """Cells pandas sees in a data line: ``n_fields``, or one more for an empty cell after a trailing
    delimiter (which the careful parser drops); ``None`` for anything else."""
    cells = raw.split(delimiter)
    if len(cells) == n_fields:
        return n_fields
    if len(cells) == n_fields + 1 and not cells[-1].strip():
        return n_fields + 1
    return None


def _clean_data(path: Path, offset: int) -> bool:
    """Whether the file from ``offset`` holds only printable ASCII, tabs and line breaks."""
    with open(path, "rb") as handle:
        handle.seek(offset)
        while chunk := handle.read(CHECK_BYTES):
            if chunk.translate(None, _CLEAN_BYTES):
                return False
    return True


def _read_frame(path: Path, offset: int, delimiter: str, width: int, n_fields: int):
    """The data block as a DataFrame of ``n_fields`` columns without missing cells, or ``None``.

    Quotes are literal characters (the careful parser splits at every delimiter too); column 0 must
    be numbers, so that a comment line among the data cannot pass as a row.
    """
    import pandas as pd

    try:
        with open(path, "rb") as handle, warnings.catch_warnings():
            warnings.simplefilter("ignore")
            handle.seek(offset)
            frame = pd.read_csv(handle, sep=delimiter, header=None, engine="c", quoting=csv.QUOTE_NONE,
                                encoding="latin-1", skip_blank_lines=True)
    except (ValueError, OverflowError, OSError):  # pandas' ParserError and EmptyDataError are ValueErrors
        return None
    if frame.shape[1] != width or frame[0].dtype.kind not in "iuf":
        return None
    if width > n_fields:
        if not frame[width - 1].isna().all():
            return None
        frame = frame.drop(columns=width - 1)
    if frame.isna().to_numpy().any():
        return None
    return frame
