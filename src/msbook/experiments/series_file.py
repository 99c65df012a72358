"""A recorded series from a CSV file, read as a stranger writes it, or refused in one line.

:func:`read_series` reads comma-, tab- or semicolon-separated text (the delimiter sniffed from
the first lines, or given), in UTF-8 with or without a byte-order mark, with LF or CRLF line
ends and quoted or unquoted names. It refuses, before reading, anything but a regular file or
standard input ("-") and files over :data:`MAX_FILE_BYTES`; while reading, a file that
changes or whose last line looks cut (a file still being written); and, after reading, a
first row of numbers (no header), names given twice, and a column that counts rows or time
(:func:`is_evenly_spaced`) taken as a signal by default.
"""

from __future__ import annotations

import csv
import io
import os
import re
import stat
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = [
    "DELIMITERS",
    "EVENLY_SPACED_TOLERANCE",
    "MAX_FILE_BYTES",
    "SNIFFED_LINES",
    "STANDARD_INPUT",
    "Series",
    "is_evenly_spaced",
    "read_bytes",
    "read_series",
    "sniff_delimiter",
]

MAX_FILE_BYTES = 200_000_000
"""The largest data file read (bytes, 200 MB), checked before reading."""
DELIMITERS = (",", "\t", ";")
"""The delimiters sniffed, in order of preference where several fit the first lines."""
SNIFFED_LINES = 20
"""Lines at the start of the file from which the delimiter is sniffed."""
EVENLY_SPACED_TOLERANCE = 1e-6
"""A column is evenly spaced when every difference is within this share of the first one."""
STANDARD_INPUT = "-"
"""The path that names standard input."""

_DELIMITER_NAMES = {",": "commas", "\t": "tabs", ";": "semicolons"}


@dataclass(frozen=True)
class Series:
    """A recorded series: outputs y_t and inputs u_t, t = 1..T, with their column names.

    Parameters
    ----------
    outputs : numpy.ndarray, shape (T, d_y)
        y_1, ..., y_T.
    inputs : numpy.ndarray, shape (T, d_u)
        u_1, ..., u_T (d_u = 0: no inputs).
    output_names, input_names : tuple of str
        The columns' names.
    """

    outputs: np.ndarray
    inputs: np.ndarray
    output_names: tuple[str, ...]
    input_names: tuple[str, ...]


def read_series(
    path: str | Path,
    input_names: tuple[str, ...] = (),
    output_names: tuple[str, ...] | None = None,
    delimiter: str | None = None,
) -> Series:
    """Read a CSV file: one header row naming the columns, one numeric column per signal.

    Parameters
    ----------
    path : str or Path
        A regular file of at most :data:`MAX_FILE_BYTES`, or "-" for standard input.
    input_names : tuple of str
        The columns that are inputs u_t.
    output_names : tuple of str, optional
        The columns that are outputs y_t; by default every column not in ``input_names``,
        where a column that is evenly spaced (:func:`is_evenly_spaced`: a row number or a
        time stamp) is refused.
    delimiter : str, optional
        The delimiter (default: sniffed from the first :data:`SNIFFED_LINES` lines among
        :data:`DELIMITERS`).

    Returns
    -------
    Series
        The columns named, in the order named (the outputs by default in the file's order).
        Columns that are neither outputs nor inputs are not read.

    Raises
    ------
    ValueError
        One line, naming the file: if it is not a regular file or standard input, is larger
        than :data:`MAX_FILE_BYTES`, cannot be read, is not UTF-8 text, changes while it is
        read or ends in a cut line; if the first row is all numbers (no header), a column is
        unnamed or named twice, a name is given twice or as both input and output, a named
        column does not exist, no output is left, a row has another number of cells than the
        header, a cell is missing or not a finite number, or a default output is evenly
        spaced.

    Examples
    --------
    The example series shipped with msbook, one output column:

    >>> import msbook as ms
    >>> series = ms.read_series(ms.example_csv())
    >>> series.outputs.shape, series.inputs.shape, series.output_names
    ((7980, 1), (7980, 0), ('width',))
    """
    name = "standard input" if str(path) == STANDARD_INPUT else f"data file {str(path)!r}"
    input_names, output_names = _checked_names(input_names, output_names)
    raw = read_bytes(path)
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as error:
        utf16 = raw.startswith((b"\xff\xfe", b"\xfe\xff"))
        hint = " (it is UTF-16: save it as UTF-8)" if utf16 else ""
        raise ValueError(
            f"{name} is not UTF-8 text (byte {error.start} cannot be decoded){hint}"
        ) from None
    if "\x00" in text:
        raise ValueError(f"{name} is not a text file (it holds NUL bytes)")
    delimiter = sniff_delimiter(text) if delimiter is None else delimiter
    try:
        rows = [row for row in csv.reader(io.StringIO(text, newline=""), **_dialect(delimiter))]
    except csv.Error as error:
        raise ValueError(f"{name} is not a CSV text file: {error}") from None
    # a file cut while it is written ends without a line break (a complete one ends with it)
    cut = bool(text) and not text.endswith(("\n", "\r"))
    numbered = [
        (line, row) for line, row in enumerate(rows, start=1) if any(c.strip() for c in row)
    ]
    if len(numbered) < 2:
        raise ValueError(f"{name} needs a header row and at least one data row")
    header = [cell.strip() for cell in numbered[0][1]]
    if all(_is_number(cell) for cell in header):
        raise ValueError(
            f"the first row of {name} is all numbers: a header row naming the columns is required"
        )
    _check_header(header, name)
    for option, names in (("--inputs", input_names), ("--outputs", output_names or ())):
        unknown = [column for column in names if column not in header]
        if unknown:
            raise ValueError(
                f"{option}: {name} has no column named {unknown[0]!r} "
                f"(columns: {', '.join(header)}; split at {_split_at(delimiter)})"
            )
    named = output_names is not None
    if output_names is None:
        output_names = tuple(column for column in header if column not in input_names)
        numeric = [column for column in output_names if _is_number(column)]
        if numeric:
            raise ValueError(
                f"column {numeric[0]!r} of {name} is named by a number: is the first row data? "
                "a header row naming the columns is required (or name the signals with "
                "--outputs)"
            )
    if not output_names:
        raise ValueError("every column is an input: at least one output column is needed")
    wanted = [header.index(column) for column in output_names + input_names]
    values = _parse(numbered[1:], header, wanted, name, delimiter, cut)
    if not named:
        for position, column in enumerate(output_names):
            if is_evenly_spaced(values[:, position]):
                raise ValueError(
                    f"column {column!r} of {name} is evenly spaced, an index or a time stamp "
                    "rather than a signal; name the signals with --outputs (and --inputs) to "
                    "leave it out"
                )
    d_y = len(output_names)
    return Series(
        outputs=values[:, :d_y],
        inputs=values[:, d_y:],
        output_names=tuple(output_names),
        input_names=tuple(input_names),
    )


def _checked_names(
    input_names: tuple[str, ...], output_names: tuple[str, ...] | None
) -> tuple[tuple[str, ...], tuple[str, ...] | None]:
    """The names as tuples, refused where one is empty, given twice, or input and output."""
    input_names = tuple(input_names)
    output_names = None if output_names is None else tuple(output_names)
    for option, names in (("--inputs", input_names), ("--outputs", output_names or ())):
        if "" in names:
            raise ValueError(f"{option}: an empty column name (names are separated by commas)")
        twice = sorted({column for column in names if names.count(column) > 1})
        if twice:
            raise ValueError(f"{option}: column {twice[0]!r} is named twice")
    both = [column for column in output_names or () if column in input_names]
    if both:
        raise ValueError(f"column {both[0]!r} is named in both --inputs and --outputs")
    return input_names, output_names


def _check_header(header: list[str], name: str) -> None:
    """Refuse an unnamed column or a name that appears twice in the header row."""
    for position, column in enumerate(header, start=1):
        if not column:
            raise ValueError(
                f"the header row of {name} must name every column once: column {position} "
                "has no name"
            )
        if header.count(column) > 1:
            raise ValueError(
                f"the header row of {name} must name every column once: {column!r} appears "
                f"{header.count(column)} times"
            )


def _parse(
    rows: list[tuple[int, list[str]]],
    header: list[str],
    wanted: list[int],
    name: str,
    delimiter: str,
    cut: bool,
) -> np.ndarray:
    """The ``wanted`` columns of the data rows as floats; one-line errors naming the line."""
    values = np.empty((len(rows), len(wanted)))
    last = len(rows) - 1
    for index, (line, row) in enumerate(rows):
        cut_here = cut and index == last
        if len(row) != len(header):
            if cut_here:
                raise ValueError(_cut_message(name, line, "fewer cells than the header"))
            raise ValueError(
                f"line {line} of {name} has {len(row)} cells, the header {len(header)} "
                f"(split at {_split_at(delimiter)})"
            )
        for position, column in enumerate(wanted):
            cell = row[column].strip()
            if not cell:
                if cut_here:
                    raise ValueError(_cut_message(name, line, "a missing value"))
                raise ValueError(f"line {line}, column {header[column]!r}: missing value")
            try:
                values[index, position] = float(cell)
            except ValueError:
                if cut_here:
                    raise ValueError(_cut_message(name, line, f"{cell!r}")) from None
                hint = ""
                if "," in cell and delimiter != ",":
                    hint = " (a decimal comma? write numbers with a decimal point)"
                raise ValueError(
                    f"line {line}, column {header[column]!r}: {cell!r} is not a number{hint}"
                ) from None
    if cut and rows:
        line, row = rows[-1]
        for column in wanted:
            digits = [_fraction_digits(r[column]) for _, r in rows[-101:-1]]
            if len(digits) >= 2 and _fraction_digits(row[column]) < min(digits):
                raise ValueError(
                    _cut_message(name, line, f"{row[column].strip()!r} has fewer digits")
                )
    if not np.all(np.isfinite(values)):
        row, position = np.argwhere(~np.isfinite(values))[0]
        raise ValueError(
            f"line {rows[row][0]}, column {header[wanted[position]]!r}: the value is not finite "
            "(nan, inf or beyond floating point)"
        )
    return values


def _split_at(delimiter: str) -> str:
    return _DELIMITER_NAMES.get(delimiter, repr(delimiter))


def _cut_message(name: str, line: int, what: str) -> str:
    return (
        f"{name} ends in a cut line (line {line}: {what}, and no line break): is the file "
        "still being written?"
    )


_FRACTION = re.compile(r"^[+-]?\d*\.(\d*)")


def _fraction_digits(cell: str) -> int:
    """Digits after the decimal point of a number as written (0 without one)."""
    match = _FRACTION.match(cell.strip())
    return len(match.group(1)) if match else 0


def _is_number(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


def _dialect(delimiter: str) -> dict:
    return {"delimiter": delimiter, "skipinitialspace": True}


def sniff_delimiter(text: str) -> str:
    """The delimiter of CSV ``text``: the one of :data:`DELIMITERS` that splits its first lines.

    A candidate must split the header row and every one of the first :data:`SNIFFED_LINES`
    lines into the same number of cells; where several do, :class:`csv.Sniffer` chooses among
    them (and the first of :data:`DELIMITERS` where it cannot).

    Parameters
    ----------
    text : str
        The file's text.

    Returns
    -------
    str
        The delimiter; "," where none splits the lines (a single column).
    """
    lines = [line for line in text.splitlines()[: SNIFFED_LINES + 1] if line.strip()]
    sample = "\n".join(lines)
    fitting = []
    for candidate in DELIMITERS:
        try:
            counts = {len(row) for row in csv.reader(lines, **_dialect(candidate))}
        except csv.Error:
            continue
        if len(counts) == 1 and counts.pop() > 1:
            fitting.append(candidate)
    if len(fitting) <= 1:
        return fitting[0] if fitting else DELIMITERS[0]
    try:
        sniffed = csv.Sniffer().sniff(sample, delimiters="".join(fitting)).delimiter
    except csv.Error:
        return fitting[0]
    return sniffed if sniffed in fitting else fitting[0]


def read_bytes(path: str | Path, limit: int | None = None) -> bytes:
    """The bytes of a regular file or of standard input ("-"), refused before reading otherwise.

    A path that is not a regular file (a directory, a FIFO, a device such as /dev/zero) is
    refused from its :func:`os.stat`, so nothing blocks or grows without end; so is a file of
    more than ``limit`` bytes. The file is opened without blocking and checked again on its
    descriptor, and refused if its size or modification time changes while it is read.

    Parameters
    ----------
    path : str or Path
        The file, or "-".
    limit : int, optional
        The most bytes read (default :data:`MAX_FILE_BYTES`).

    Returns
    -------
    bytes
        The file's contents.

    Raises
    ------
    ValueError
        One line, naming the file.
    """
    limit = MAX_FILE_BYTES if limit is None else limit
    if str(path) == STANDARD_INPUT:
        stream = sys.stdin.buffer if hasattr(sys.stdin, "buffer") else None
        data = stream.read(limit + 1) if stream else sys.stdin.read(limit + 1).encode()
        if len(data) > limit:
            raise ValueError(f"standard input holds more than {limit:,} bytes, the most read")
        return data
    name = f"data file {str(path)!r}"
    try:
        _check_regular(os.stat(path), name, limit)
        descriptor = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except OSError as error:
        raise ValueError(f"{name} cannot be read: {error.strerror}") from None
    try:
        before = os.fstat(descriptor)
        _check_regular(before, name, limit)  # the path may have changed since os.stat
        with os.fdopen(descriptor, "rb", closefd=False) as handle:
            data = handle.read(limit + 1)
        after = os.fstat(descriptor)
    except OSError as error:
        raise ValueError(f"{name} cannot be read: {error.strerror}") from None
    finally:
        os.close(descriptor)
    changed = (before.st_size, before.st_mtime_ns) != (after.st_size, after.st_mtime_ns)
    if changed or len(data) != before.st_size:
        raise ValueError(f"{name} changed while it was read: is it still being written?")
    return data


def _check_regular(status: os.stat_result, name: str, limit: int) -> None:
    """Refuse what is not a regular file, or a file larger than ``limit`` bytes."""
    if not stat.S_ISREG(status.st_mode):
        kind = (
            "a directory"
            if stat.S_ISDIR(status.st_mode)
            else "a FIFO (named pipe)"
            if stat.S_ISFIFO(status.st_mode)
            else "a device"
            if stat.S_ISCHR(status.st_mode) or stat.S_ISBLK(status.st_mode)
            else "not a regular file"
        )
        raise ValueError(
            f"{name} is {kind}: only a regular file, or '-' for standard input, is read"
        )
    if status.st_size > limit:
        raise ValueError(
            f"{name} has {status.st_size:,} bytes, more than the {limit:,} read "
            "(MAX_FILE_BYTES); pass a part of the series"
        )


def is_evenly_spaced(column: np.ndarray, tolerance: float = EVENLY_SPACED_TOLERANCE) -> bool:
    """Whether a column is an arithmetic progression: a row number, an index or a time stamp.

    Parameters
    ----------
    column : numpy.ndarray, shape (T,)
        The values.
    tolerance : float
        Every difference is within this share of the first, which is nonzero (the rounding of
        printed time stamps such as 1949.0833 passes).

    Returns
    -------
    bool
        True for T >= 3 rows whose differences are all (to ``tolerance``) one nonzero step.
    """
    if column.shape[0] < 3:
        return False
    with np.errstate(over="ignore", invalid="ignore"):
        steps = np.diff(column)
        first = steps[0]
        if first == 0 or not np.isfinite(first):
            return False
        return bool(np.all(np.abs(steps - first) <= tolerance * abs(first)))
