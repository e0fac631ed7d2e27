"""The program file the drive executes: ``program.csv``, format 1.

:class:`Program` holds set-points in memory; :class:`ProgramWriter` streams them to disk in
chunks (:func:`write_program` writes a whole one); :func:`read_program` reads a file back and
:func:`iter_program` reads it in chunks without loading it whole. The format (header, columns,
units) is described in ``docs/planning.md``, "Program format".
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import IO

import numpy as np
from numpy.typing import NDArray

from hoseprint._checks import integer
from hoseprint._types import F64
from hoseprint.errors import ArgumentError, HoseprintError

__all__ = [
    "FORMAT_VERSION",
    "Program",
    "ProgramFormatError",
    "ProgramWriteError",
    "ProgramWriter",
    "iter_program",
    "program_columns",
    "read_program",
    "write_program",
]

#: Version of the ``program.csv`` format written by :func:`write_program`.
FORMAT_VERSION = 1

#: Rows per chunk of :func:`iter_program` (and of the planner's streamed output).
CHUNK_ROWS = 65_536

_WRITE_ROWS = 4096  # rows formatted at a time (Python floats and strings: ~1 kB a row)

_REQUIRED = ("t_s", "flow_lpm", "printing", "layer", "speed_mps") + tuple(
    f"{q}_{a}_m" for q in ("nozzle", "platform") for a in "xyz"
)


class ProgramFormatError(HoseprintError):
    """A program file that is not in the documented format (names the file and the line)."""


class ProgramWriteError(HoseprintError):
    """Rows a :class:`ProgramWriter` cannot write: it is closed, or their columns are not its
    header's (names the file)."""


def program_columns(n_sections: int, n_tendons: int, axis_names: tuple[str, ...] = ()
                    ) -> tuple[str, ...]:
    """Column names of a program, in file order (``docs/planning.md``, "Program format")."""
    return (
        ("t_s",)
        + tuple(f"{q}_{s + 1}_rad" for s in range(n_sections) for q in ("theta", "phi"))
        + tuple(f"l_{i + 1}_m" for i in range(n_tendons))
        + ("nozzle_x_m", "nozzle_y_m", "nozzle_z_m")
        + ("platform_x_m", "platform_y_m", "platform_z_m")
        + ("flow_lpm", "printing", "layer", "speed_mps")
        + tuple(axis_names)
    )


@dataclass(frozen=True)
class Program:
    """A timed program: one row per set-point (``M`` rows).

    Attributes
    ----------
    t_s
        ``(M,)`` times ``k / rate_hz``, s.
    shape
        ``(M, K, 2)`` of ``(theta, phi)`` per section, rad (``phi`` unwrapped over time).
    tendon_lengths_m
        ``(M, n_tendons)`` tendon lengths, m (the model applied to ``shape``).
    nozzle_w, platform_w
        ``(M, 3)`` nozzle and platform positions in W, m.
    flow_lpm
        ``(M,)`` pump flow, L/min (0 on travel).
    printing
        ``(M,)`` bool.
    layer
        ``(M,)`` 0-based layer.
    speed_mps
        ``(M,)`` planned nozzle speed, m/s.
    axes
        ``(M, n_axes)`` extra mount axes (cable lengths, m), possibly ``(M, 0)``.
    axis_names
        Their column names.
    meta
        Header values (``robot``, ``model``, ``mount``, ``rate_hz``, ...).
    """

    t_s: F64
    shape: F64
    tendon_lengths_m: F64
    nozzle_w: F64
    platform_w: F64
    flow_lpm: F64
    printing: NDArray[np.bool_]
    layer: NDArray[np.int64]
    speed_mps: F64
    axes: F64
    axis_names: tuple[str, ...]
    meta: dict[str, str] = field(default_factory=dict)

    @property
    def n_setpoints(self) -> int:
        """Number of rows ``M``."""
        return int(self.t_s.shape[0])

    @property
    def rate_hz(self) -> float:
        """Set-point rate from the header, Hz."""
        return float(self.meta["rate_hz"])

    @property
    def columns(self) -> tuple[str, ...]:
        """Column names in file order."""
        return program_columns(self.shape.shape[1], self.tendon_lengths_m.shape[1], self.axis_names)

    def table(self) -> F64:
        """All columns as one ``(M, C)`` float array, in :attr:`columns` order."""
        m = self.n_setpoints
        return np.column_stack(
            [
                self.t_s,
                self.shape.reshape(m, -1),
                self.tendon_lengths_m,
                self.nozzle_w,
                self.platform_w,
                self.flow_lpm,
                self.printing.astype(np.float64),
                self.layer.astype(np.float64),
                self.speed_mps,
                self.axes.reshape(m, -1),
            ]
        )

    def column(self, name: str) -> F64:
        """One column by name.

        Raises
        ------
        KeyError
            For an unknown name (the message lists the columns).
        """
        cols = self.columns
        if name not in cols:
            raise KeyError(f"no column {name!r}; columns: {', '.join(cols)}")
        return self.table()[:, cols.index(name)]

    def rows(self, index: NDArray[np.intp] | slice) -> Program:
        """The program restricted to some rows (same header)."""
        return Program(
            t_s=self.t_s[index], shape=self.shape[index],
            tendon_lengths_m=self.tendon_lengths_m[index],
            nozzle_w=self.nozzle_w[index], platform_w=self.platform_w[index],
            flow_lpm=self.flow_lpm[index], printing=self.printing[index],
            layer=self.layer[index], speed_mps=self.speed_mps[index], axes=self.axes[index],
            axis_names=self.axis_names, meta=dict(self.meta),
        )

    @staticmethod
    def concatenate(parts: list[Program]) -> Program:
        """Rows of several programs with the same columns, in order (the first one's header).

        Raises
        ------
        ArgumentError
            For an empty list.
        """
        if not parts:
            raise ArgumentError("Program.concatenate: parts must not be empty, got []")
        first = parts[0]
        names = ("t_s", "shape", "tendon_lengths_m", "nozzle_w", "platform_w", "flow_lpm",
                 "printing", "layer", "speed_mps", "axes")
        return Program(**{k: np.concatenate([getattr(p, k) for p in parts]) for k in names},
                       axis_names=first.axis_names, meta=dict(first.meta))


def _header(meta_in: dict[str, str], columns: tuple[str, ...], has_axes: bool) -> list[str]:
    meta = dict(meta_in)
    meta["format"] = str(FORMAT_VERSION)
    meta.setdefault(
        "units",
        "t_s s; theta/phi rad; l_i_m tendon length m; nozzle/platform m; flow_lpm L/min; "
        "printing 0/1; layer 0-based index; speed_mps m/s (planned nozzle speed)"
        + ("; cable_k_m cable length m" if has_axes else ""),
    )
    meta.setdefault("frame", "world W: z up, origin on the bed; hose base B: R_WB = diag(1,-1,-1)")
    order = ["format", "robot", "model", "mount", "rate_hz", "units", "frame", "job"]
    keys = [k for k in order if k in meta] + [k for k in meta if k not in order]
    lines = [f"# hoseprint program, format {FORMAT_VERSION}"]
    for k in keys:
        value = str(meta[k]).replace("\n", " ")
        lines.append(f"# {k}: {value}")
    lines.append(f"# columns: {len(columns)}")
    return lines


class ProgramWriter:
    """Write ``program.csv`` (format 1) a chunk of rows at a time.

    Floats are written with 10 significant digits (0.1 µm on a 1 m tendon), ``printing`` and
    ``layer`` as integers. Rows go to ``PATH.partial`` and the file is renamed to ``path``
    by :meth:`close`; :meth:`abort` (or leaving a ``with`` block by an exception) removes it,
    so a failed plan leaves no program behind.

    Parameters
    ----------
    path
        The file to write (its folder is created).
    meta
        Header values (``robot``, ``model``, ``mount``, ``rate_hz``, ``job``, ...).
    n_sections, n_tendons
        Number of ``theta/phi`` pairs and of tendon columns.
    axis_names
        Extra mount-axis columns (cable lengths), possibly empty.
    """

    def __init__(self, path: str | Path, meta: dict[str, str], n_sections: int, n_tendons: int,
                 axis_names: tuple[str, ...] = ()) -> None:
        self.path = Path(path)
        self.columns = program_columns(n_sections, n_tendons, axis_names)
        self.rows_written = 0
        ints = {self.columns.index("printing"), self.columns.index("layer")}
        self._fmt = ",".join("%d" if i in ints else "%.10g" for i in range(len(self.columns)))
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._partial = self.path.with_name(self.path.name + ".partial")
        self._fh: IO[str] | None = self._partial.open("w", encoding="utf-8", newline="\n")
        self._fh.write("\n".join(_header(meta, self.columns, bool(axis_names))) + "\n")
        self._fh.write(",".join(self.columns) + "\n")

    def write(self, program: Program) -> None:
        """Append the rows of ``program`` (its columns must match the writer's)."""
        if self._fh is None:
            raise ProgramWriteError(f"{self.path}: the writer is closed")
        if program.columns != self.columns:
            raise ProgramWriteError(
                f"{self.path}: rows with columns {program.columns} do not match the header "
                f"{self.columns}"
            )
        if program.n_setpoints == 0:
            return
        fmt = self._fmt
        table = program.table()
        for i in range(0, table.shape[0], _WRITE_ROWS):  # bounded text in memory
            rows = table[i : i + _WRITE_ROWS].tolist()
            self._fh.write("\n".join([fmt % tuple(r) for r in rows]))
            self._fh.write("\n")
        self.rows_written += program.n_setpoints

    def close(self) -> Path:
        """Finish the file (rename it into place); returns its path."""
        if self._fh is not None:
            self._fh.close()
            self._fh = None
            os.replace(self._partial, self.path)
        return self.path

    def abort(self) -> None:
        """Drop what was written."""
        if self._fh is not None:
            self._fh.close()
            self._fh = None
        self._partial.unlink(missing_ok=True)

    def __enter__(self) -> ProgramWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def write_program(program: Program, path: str | Path) -> Path:
    """Write ``program`` as ``program.csv`` format 1; returns the path.

    Floats are written with 10 significant digits, ``printing`` and ``layer`` as integers
    (``docs/planning.md``, "Program format").
    """
    k, n = program.shape.shape[1], program.tendon_lengths_m.shape[1]
    with ProgramWriter(path, program.meta, k, n, program.axis_names) as out:
        for i in range(0, program.n_setpoints, CHUNK_ROWS):
            out.write(program.rows(slice(i, i + CHUNK_ROWS)))
    return out.path


# -- reading -------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Layout:
    meta: dict[str, str]
    header: list[str]
    data_line: int  # 1-based line number of the first data row
    k: int
    n: int
    axis_names: tuple[str, ...]


def _open(path: Path) -> IO[str]:
    """Open a program for reading; a missing file or a folder is a :class:`ProgramFormatError`."""
    if path.is_dir():
        raise ProgramFormatError(f"{path}: is a folder, not a program file")
    try:
        return path.open("r", encoding="utf-8")
    except FileNotFoundError:
        raise ProgramFormatError(f"{path}: no such program file") from None
    except OSError as exc:
        raise ProgramFormatError(f"{path}: cannot be read: {exc.strerror or exc}") from None


#: The longest header or comment line a program may have, characters.
MAX_HEADER_LINE = 65_536
#: The longest data line, characters per column (a float's 17 digits, its sign, point and
#: exponent, and room): a longer line is refused as soon as it is read, whatever its length.
MAX_CELL_CHARS = 64


def _bounded_lines(path: Path, fh: IO[str], first_line: int, limit: int) -> Iterator[str]:
    """The lines of ``fh``, each read with at most ``limit + 1`` characters in memory; a line
    longer than ``limit`` is a :class:`ProgramFormatError` naming it (memory and time stay
    bounded for a file of one endless line)."""
    line_no = first_line
    while True:
        raw = fh.readline(limit + 1)
        if not raw:
            return
        line_no += 1
        if len(raw) > limit and not raw.endswith("\n"):
            raise ProgramFormatError(
                f"{path}: line {line_no} is longer than {limit} characters, more than the "
                f"program format allows (docs/planning.md, \"Program format\")")
        yield raw


def _layout(path: Path, fh: IO[str]) -> _Layout:
    meta: dict[str, str] = {}
    header: list[str] | None = None
    line_no = 0
    try:
        for raw in _bounded_lines(path, fh, 0, MAX_HEADER_LINE):
            line_no += 1
            line = raw.strip()
            if line.startswith("#"):
                body = line[1:].strip()
                if ":" in body:
                    key, value = body.split(":", 1)
                    meta[key.strip()] = value.strip()
                continue
            if line:
                header = [c.strip() for c in line.split(",")]
                break
    except UnicodeDecodeError as exc:
        raise ProgramFormatError(f"{path}: not UTF-8 text ({exc.reason})") from None
    if header is None:
        raise ProgramFormatError(f"{path}: no header row of column names")
    if meta.get("format") != str(FORMAT_VERSION):
        raise ProgramFormatError(
            f"{path}: format must be {FORMAT_VERSION}, got {meta.get('format')!r}"
        )
    missing = [c for c in _REQUIRED if c not in header]
    if missing:
        raise ProgramFormatError(f"{path}: missing column {missing[0]!r}")
    k = 0
    while f"theta_{k + 1}_rad" in header:
        k += 1
    n = 0
    while f"l_{n + 1}_m" in header:
        n += 1
    if k == 0 or n == 0:
        raise ProgramFormatError(f"{path}: no theta_1_rad/phi_1_rad or l_1_m columns")
    no_phi = [f"phi_{s + 1}_rad" for s in range(k) if f"phi_{s + 1}_rad" not in header]
    if no_phi:
        raise ProgramFormatError(f"{path}: missing column {no_phi[0]!r}")
    axis_names = tuple(c for c in header if c.startswith("cable_"))
    return _Layout(meta, header, line_no + 1, k, n, axis_names)


def _parse_rows(path: Path, lines: list[str], first_line: int, width: int) -> F64:
    """``(R, width)`` floats of data lines; a bad cell or count names its line and column."""
    out = np.empty((len(lines), width))
    for r, line in enumerate(lines):
        cells = line.split(",")
        if len(cells) != width:
            raise ProgramFormatError(
                f"{path}: line {first_line + r}: {len(cells)} values, the header names {width}"
            )
        try:
            out[r] = [float(c) for c in cells]
        except ValueError:
            bad = next(c for c in cells if not _is_float(c))
            raise ProgramFormatError(
                f"{path}: line {first_line + r}: {bad.strip()!r} is not a number"
            ) from None
    return out


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _program(layout: _Layout, data: F64) -> Program:
    col = {name: data[:, i] for i, name in enumerate(layout.header)}
    k, n, axis_names = layout.k, layout.n, layout.axis_names
    shape = np.stack(
        [np.stack([col[f"theta_{s + 1}_rad"], col[f"phi_{s + 1}_rad"]], axis=-1) for s in range(k)],
        axis=1,
    ) if data.shape[0] else np.zeros((0, k, 2))
    m = data.shape[0]
    return Program(
        t_s=col["t_s"].copy(),
        shape=shape,
        tendon_lengths_m=np.column_stack([col[f"l_{i + 1}_m"] for i in range(n)]).reshape(m, n),
        nozzle_w=np.column_stack([col[f"nozzle_{a}_m"] for a in "xyz"]).reshape(m, 3),
        platform_w=np.column_stack([col[f"platform_{a}_m"] for a in "xyz"]).reshape(m, 3),
        flow_lpm=col["flow_lpm"].copy(),
        printing=col["printing"] != 0,
        layer=col["layer"].astype(np.int64),
        speed_mps=col["speed_mps"].copy(),
        axes=(np.column_stack([col[a] for a in axis_names]) if axis_names
              else np.zeros((m, 0))).reshape(m, len(axis_names)),
        axis_names=axis_names,
        meta=dict(layout.meta),
    )


def _check_chunk(path: Path, layout: _Layout, data: F64, line_of_row: list[int],
                 t_prev: float) -> float:
    """Finite cells and strictly increasing ``t_s``; returns the chunk's last time."""
    bad = ~np.isfinite(data)
    if bad.any():
        r, c = (int(v) for v in np.argwhere(bad)[0])
        raise ProgramFormatError(
            f"{path}: line {line_of_row[r]}: column {layout.header[c]} is {float(data[r, c])!r}; "
            "every cell must be a finite number"
        )
    for name, what in (("printing", "0 or 1"), ("layer", "a whole number >= 0")):
        v = data[:, layout.header.index(name)]
        bad = ((v != 0) & (v != 1)) if name == "printing" else ((v < 0) | (v != np.round(v)))
        if bad.any():
            r = int(np.argmax(bad))
            raise ProgramFormatError(
                f"{path}: line {line_of_row[r]}: {name} is {float(v[r])!r}; it must be {what}")
    t = data[:, layout.header.index("t_s")]
    if t.size:
        prev = np.concatenate([[t_prev], t[:-1]])
        back = np.flatnonzero(t <= prev)
        if back.size:
            r = int(back[0])
            raise ProgramFormatError(
                f"{path}: line {line_of_row[r]}: t_s = {float(t[r])!r} s does not increase (the "
                f"row before has t_s = {float(prev[r])!r} s); t_s must be strictly increasing"
            )
        return float(t[-1])
    return t_prev


def iter_program(path: str | Path, chunk_rows: int = CHUNK_ROWS) -> Iterator[Program]:
    """Read a ``program.csv`` (format 1) in chunks of at most ``chunk_rows`` rows.

    Only one chunk is held in memory at a time (the drive streams a program this way). Each
    chunk is a :class:`Program` with the file's header; their rows in order are the file's.

    Raises
    ------
    ProgramFormatError
        A missing file or a folder; a missing header or column; a format other than 1; a row
        with the wrong number of values, a cell that is not a finite number, or ``t_s`` that
        does not increase (the message names the file, the line and the column).
    ArgumentError
        ``chunk_rows`` not an integer >= 1.
    """
    integer("chunk_rows", chunk_rows, 1)
    p = Path(path)
    with _open(p) as fh:
        layout = _layout(p, fh)
        width = len(layout.header)
        line_no = layout.data_line - 1
        t_prev = -math.inf
        lines: list[str] = []
        numbers: list[int] = []
        try:
            for raw in _bounded_lines(path, fh, line_no, MAX_CELL_CHARS * width + 16):
                line_no += 1
                line = raw.strip()
                if not line or line.startswith("#"):
                    continue
                lines.append(line)
                numbers.append(line_no)
                if len(lines) == chunk_rows:
                    data = _rows(p, lines, numbers, width)
                    t_prev = _check_chunk(p, layout, data, numbers, t_prev)
                    yield _program(layout, data)
                    lines, numbers = [], []
        except UnicodeDecodeError as exc:
            raise ProgramFormatError(
                f"{p}: after line {line_no}: not UTF-8 text ({exc.reason})"
            ) from None
        if lines or t_prev == -math.inf:
            data = _rows(p, lines, numbers, width)
            _check_chunk(p, layout, data, numbers, t_prev)
            yield _program(layout, data)


def _rows(path: Path, lines: list[str], numbers: list[int], width: int) -> F64:
    """Parse data lines (numpy's C parser; on failure, line by line to name the bad line)."""
    if not lines:
        return np.zeros((0, width))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            data = np.loadtxt(lines, delimiter=",", ndmin=2, dtype=np.float64)
        if data.shape[1] == width:
            return data
    except (ValueError, UserWarning):
        pass
    out = np.empty((len(lines), width))
    for r, (line, no) in enumerate(zip(lines, numbers, strict=True)):
        out[r] = _parse_rows(path, [line], no, width)[0]
    return out


def read_program(path: str | Path) -> Program:
    """Read a ``program.csv`` (format 1) back into one :class:`Program`.

    For a long program prefer :func:`iter_program`, which holds one chunk at a time.

    Raises
    ------
    ProgramFormatError
        As :func:`iter_program`.
    """
    return Program.concatenate(list(iter_program(path)))
