"""Reading damper-rig exports into :class:`~shockid.rigdata.measurement.Measurement` objects.

Public functions: :func:`read_rig_file` (one file) and :func:`read_rig_series` (several files or a
folder). Layout and header handling are in :mod:`shockid.rigdata.text`, column detection and units in
:mod:`shockid.rigdata.columns`. The file's sign convention comes from ``sign``, else from a comment or
preamble line of the file (``# sign: extension-positive``, or the note that ``shockid simulate``
writes), else the project default ``compression-positive`` is assumed and a warning says so.

Files in the common layouts are read by pandas' C parser (:func:`shockid.rigdata.text.fast_table`);
wherever it cannot answer exactly as the careful parser (odd layouts, and every bad value, whose
message names its line), the careful parser reads the file again, so results, warnings and errors
are the same either way.
"""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path

import numpy as np

from shockid.core.errors import InputError
from shockid.rigdata.measurement import DEFAULT_SIGN, SIGN_CONVENTIONS, Measurement
from shockid.rigdata.columns import (REQUIRED_ROLES, SI_OF_ROLE, TIMESTAMP_UNIT, Column, parse_mapping, resolve_columns,
                          to_si, why_missing)
from shockid.rigdata.text import FastTable, NeedsCarefulParser, RigTable, fast_table, parse_table

RIG_FILE_SUFFIXES = (".csv", ".tsv", ".txt", ".dat")
OPTIONAL_ROLES = ("velocity", "temperature")
MAX_ASSUMED_STROKE = 1.0  # m; a unit-less displacement column with a larger stroke is not in metres
_SIGN_IN_TEXT = re.compile(r"(compression|extension)[\s_-]*positive", re.IGNORECASE)
PARSERS = ("auto", "careful")


def read_rig_file(path: str | Path, columns: str | None = None, sign: str | None = None, *,
                  discard_cycles: int = 1, recenter: bool = True, parser: str = "auto") -> Measurement:
    """Read one rig export into a checked :class:`Measurement` (SI, compression-positive).

    ``columns`` is an explicit mapping such as ``'time=0:s,displacement=1:mm,force=3:N'`` (column
    names or 0-based indices; a unit ``-N`` reverses a column); ``sign`` is the file's convention,
    ``'compression-positive'`` or ``'extension-positive'``; ``parser='careful'`` skips the fast path
    (same result, slower). Raises :class:`InputError` naming the file, line and column for anything
    it cannot trust.
    """
    path = Path(path)
    sign = _check_sign(sign)
    mapping = parse_mapping(columns)
    if parser not in PARSERS:
        raise InputError(f"parser '{parser}': expected {' or '.join(PARSERS)}")
    columns = None
    if parser == "auto":
        try:
            columns = _checked_columns(fast_table(path), mapping, sign)
        except NeedsCarefulParser:
            pass  # the careful parser reads it again and says exactly what and where
    if columns is None:
        columns = _checked_columns(parse_table(path), mapping, sign)
    # the table (its cells) is gone by now: only the SI columns stay for the analysis
    values, metadata = columns
    return Measurement.from_arrays(values.pop("time"), values.pop("displacement"), values.pop("force"),
                                   values.pop("velocity", None), values.pop("temperature", None), **metadata,
                                   discard_cycles=discard_cycles, recenter=recenter)


def _checked_columns(table: RigTable | FastTable | None, mapping: dict, sign: str | None) -> tuple[dict, dict] | None:
    """The SI, compression-positive columns of a parsed table by role, and the
    :meth:`Measurement.from_arrays` metadata (see :func:`read_rig_file`); ``None`` for no table."""
    if table is None:
        return None
    path = table.path
    found = resolve_columns(table.labels, table.units_row, table.n_fields, mapping)
    missing = [role for role in REQUIRED_ROLES if role not in found]
    if missing:
        n = table.n_fields
        listed = "columns " + ", ".join(f"{i}: '{label}'" for i, label in enumerate(table.labels)) if table.labels \
            else f"{n} unnamed column{'s' if n != 1 else ''}"
        hints = "".join(why_missing(role, table.labels, table.units_row) for role in missing)
        raise InputError(f"{path}: no {' or '.join(missing)} column{hints} ({listed}); expected "
                         f"names such as 'Time [s]', 'Position (mm)', 'Force [N]', or map them with "
                         f"--columns time=0:s,displacement=1:mm,force=3:N")
    if table.is_timestamp_column(found["time"].index):
        found["time"] = replace(found["time"], unit=TIMESTAMP_UNIT)
    warnings = list(table.notes) + [f"{role} not read{hint}" for role in OPTIONAL_ROLES if role not in found
                                    and (hint := why_missing(role, table.labels, table.units_row))]
    values = {role: _column_values(table, column, warnings) for role, column in found.items()}
    _check_time(table, found["time"], values["time"])
    if found["displacement"].unit is None and np.ptp(values["displacement"]) > MAX_ASSUMED_STROKE:
        raise InputError(f"{path}: {found['displacement'].describe()} has no unit, and as metres its stroke "
                         f"would be {np.ptp(values['displacement']):.3g} m: give its unit, e.g. "
                         f"--columns displacement={found['displacement'].index}:mm")
    declared, sign_source = _sign_convention(table, sign, warnings)
    if declared == "extension-positive":
        for role in ("displacement", "velocity", "force"):
            if role in values:
                np.negative(values[role], out=values[role])
    return values, {"source": str(path), "sign_convention": declared, "sign_source": sign_source,
                    "warnings": warnings, "columns": [found[role].describe() for role in found]}


def read_rig_series(paths_or_folder, columns: str | None = None, sign: str | None = None,
                    **options) -> list[Measurement]:
    """Read several rig files, or every ``.csv/.tsv/.txt/.dat`` file in a folder and its subfolders
    (in natural order: ``2Hz`` before ``10Hz``); options as for :func:`read_rig_file`."""
    items = [paths_or_folder] if isinstance(paths_or_folder, (str, Path)) else list(paths_or_folder)
    files: list[Path] = []
    for item in map(Path, items):
        if item.is_dir():
            inside = sorted((p for p in item.rglob("*") if p.is_file() and p.suffix.lower() in RIG_FILE_SUFFIXES),
                            key=lambda p: _natural_key(p.relative_to(item)))
            if not inside:
                raise InputError(f"{item}: no rig files ({', '.join(RIG_FILE_SUFFIXES)}) in this folder")
            files.extend(inside)
        else:
            files.append(item)
    if not files:
        raise InputError("no rig files given")
    return [read_rig_file(f, columns, sign, **options) for f in files]


def _natural_key(path: Path) -> list:
    return [[int(p) if p.isdigit() else p.lower() for p in re.split(r"(\d+)", part)] for part in path.parts]


def _check_sign(sign: str | None) -> str | None:
    if sign is None:
        return None
    if sign not in SIGN_CONVENTIONS:
        raise InputError(f"sign convention '{sign}': expected {' or '.join(SIGN_CONVENTIONS)}")
    return sign


def _column_values(table: RigTable | FastTable, column: Column, warnings: list[str]) -> np.ndarray:
    """SI values of a column; ISO timestamps (unit ``iso``) become seconds since the first sample."""
    if column.role == "time" and (column.unit or "").lower() == TIMESTAMP_UNIT:
        return table.timestamps(column.index)
    try:
        factor, offset = to_si(column.role, column.unit)
    except InputError as err:
        raise InputError(f"{table.path}: {column.describe()}: {err}") from None
    if column.unit is None:
        warnings.append(f"no unit for {column.describe()}: read as {SI_OF_ROLE[column.role]}")
    values = table.numbers(column.index) * factor  # a new array: the table's own stays as parsed
    values += offset
    return values


def _check_time(table: RigTable | FastTable, column: Column, time: np.ndarray) -> None:
    steps = np.diff(time)
    bad = np.flatnonzero(~(steps > 0))
    if bad.size:
        i = int(bad[0]) + 1
        what = "is duplicated" if steps[i - 1] == 0 else "goes back"
        raise InputError(f"{table.where(i, column.index)}: time {what} ({time[i]:.9g} s after {time[i - 1]:.9g} s "
                         f"on line {table.line_numbers[i - 1]}); expected strictly increasing time")


def _sign_convention(table: RigTable | FastTable, sign: str | None, warnings: list[str]) -> tuple[str, str]:
    """The file's convention and where it came from: ``given``, ``file`` or ``assumed``."""
    stated = {m.group(1).lower() + "-positive" for line in table.comments for m in _SIGN_IN_TEXT.finditer(line)}
    if sign is not None:
        if len(stated) == 1 and sign not in stated:
            warnings.append(f"the file states {stated.pop()}, but {sign} was given and is used")
        return sign, "given"
    if len(stated) == 1:
        return stated.pop(), "file"
    if stated:
        warnings.append(f"the file mentions both sign conventions: assumed {DEFAULT_SIGN}; state it with --sign")
    else:
        warnings.append(f"sign convention not stated: assumed {DEFAULT_SIGN} (the project default); "
                        "state it with --sign")
    return DEFAULT_SIGN, "assumed"
