"""The run journal: which rows of a program the board applied, in SQLite.

One file per run of a program (across its sessions and resumes; WAL, ``synchronous=FULL``):
the run's identity, a row per applied program row (commanded and measured tendon lengths, the
planned and the as-printed nozzle, flow, pressure) and the run's events (start, pauses,
faults, resumes). The runner writes it in batches; the report and the viewer read it, also
while it is written. Schema: ``docs/runner.md``, "Journal" (the file's ``job`` table and
``idx`` columns keep their names: the file format of ``SCHEMA_VERSION`` 1).
"""

from __future__ import annotations

import sqlite3
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from hoseprint._types import F64
from hoseprint.errors import HoseprintError

__all__ = [
    "EVENT_KINDS",
    "SCHEMA_VERSION",
    "STATES",
    "AppliedRows",
    "Event",
    "Journal",
    "JournalCorruptError",
    "JournalData",
    "JournalError",
    "JournalMismatchError",
    "JournalWriteError",
    "RunIdentity",
    "check_integrity",
    "journal_status",
    "post_command",
    "read_journal",
    "rows_from_arrays",
]

#: Version of the journal's schema (the ``job`` table's ``schema_version``).
SCHEMA_VERSION = 1

#: What the ``job`` table's ``state`` can be (``stopped``: the runner stopped in order, the
#: board held, on a signal or a journal it could not write; resumable).
STATES = ("running", "paused", "aborted", "faulted", "stopped", "done")

#: The kinds of event a journal records.
EVENT_KINDS = ("start", "pause", "resume", "abort", "fault", "clear", "platform_wait",
               "disconnect", "reconnect", "done", "approach", "reconcile", "prime", "home",
               "underrun", "index", "warning", "stop", "reset", "moved", "hose", "tension")

#: The commands another process can leave for the runner (the ``control`` table).
COMMANDS = ("pause", "resume", "abort")

_CONTROL_TABLE = ("CREATE TABLE IF NOT EXISTS control (id INTEGER PRIMARY KEY AUTOINCREMENT, "
                  "command TEXT NOT NULL, host_time_s REAL NOT NULL)")


class JournalError(HoseprintError):
    """A journal that cannot be opened or written (names the file and what is wrong)."""


class JournalMismatchError(JournalError):
    """A journal that belongs to another run (names the field that differs)."""


class JournalCorruptError(JournalError):
    """A journal whose file is damaged (SQLite's ``quick_check`` fails): refused, with what
    can still be read of it."""


class JournalWriteError(JournalError):
    """A journal write that failed (a full disk, an I/O error, a file made read-only): the
    write's transaction did not happen; what was written before is intact."""


@dataclass(frozen=True)
class RunIdentity:
    """What a journal belongs to: a resume is refused when any field differs.

    Attributes
    ----------
    program_sha256, robot_sha256
        SHA-256 (hex) of the program file and of the robot file's canonical TOML.
    firmware_version
        The board's firmware version, ``"major.minor.patch"``.
    n_tendons
        Tendons per set-point (the width of the length columns).
    program_path
        Where the program was when the run started (informational, not compared).
    """

    program_sha256: str
    robot_sha256: str
    firmware_version: str
    n_tendons: int
    program_path: str = ""

    _COMPARED = ("program_sha256", "robot_sha256", "firmware_version", "n_tendons")


@dataclass(frozen=True)
class AppliedRows:
    """A batch of applied set-points (``B`` rows; ``n`` tendons).

    Attributes
    ----------
    row
        ``(B,)`` the program rows (from 0), increasing.
    t_s
        ``(B,)`` program time of each set-point, s.
    host_time_s
        ``(B,)`` host wall-clock time (Unix, s) at which the board reported it applied.
    layer, printing
        ``(B,)`` the program's layer and printing flag.
    flow_lpm, pressure_bar
        ``(B,)`` commanded pump flow (L/min) and measured line pressure (bar).
    commanded_m, measured_m
        ``(B, n)`` commanded and measured (encoder) tendon lengths, m.
    nozzle_w
        ``(B, 3)`` the planned nozzle position in W, m.
    printed_w
        ``(B, 3)`` where the nozzle was (the twin at the measured lengths, or a tracker), m;
        NaN where unknown.
    platform_z_m
        ``(B,)`` the platform height, m (NaN for a fixed mount).
    """

    row: np.ndarray
    t_s: F64
    host_time_s: F64
    layer: np.ndarray
    printing: np.ndarray
    flow_lpm: F64
    pressure_bar: F64
    commanded_m: F64
    measured_m: F64
    nozzle_w: F64
    printed_w: F64
    platform_z_m: F64

    def __post_init__(self) -> None:
        b = len(np.asarray(self.row))
        for f in fields(self):
            v = np.asarray(getattr(self, f.name))
            if v.shape[:1] != (b,):
                raise JournalError(f"applied rows: {f.name} has {v.shape[:1]} rows, "
                                   f"index has {b}")
        if b and np.any(np.diff(np.asarray(self.row)) <= 0):
            raise JournalError("applied rows: index must be strictly increasing")


@dataclass(frozen=True)
class Event:
    """One journaled event: ``kind`` (one of :data:`EVENT_KINDS`), the last applied program
    row at the time (``-1`` before the first), host time (Unix, s) and a free-text detail."""

    kind: str
    row: int
    host_time_s: float
    detail: str = ""


@dataclass(frozen=True)
class JournalData:
    """A whole journal read back: the identity, the state, the applied rows and the events."""

    identity: RunIdentity
    state: str
    rows: AppliedRows
    events: list[Event] = field(default_factory=list)
    meta: dict[str, str] = field(default_factory=dict)

    @property
    def last_row(self) -> int:
        """The last applied program row, ``-1`` when none was applied."""
        return int(self.rows.row[-1]) if len(self.rows.row) else -1


def _columns(n: int) -> list[tuple[str, str]]:
    cols = [("idx", "INTEGER PRIMARY KEY"), ("t_s", "REAL NOT NULL"),
            ("host_time_s", "REAL NOT NULL"), ("layer", "INTEGER NOT NULL"),
            ("printing", "INTEGER NOT NULL"), ("flow_lpm", "REAL NOT NULL"),
            ("pressure_bar", "REAL NOT NULL")]
    cols += [(f"l_cmd_{i + 1}_m", "REAL NOT NULL") for i in range(n)]
    cols += [(f"l_meas_{i + 1}_m", "REAL NOT NULL") for i in range(n)]
    cols += [(f"nozzle_{a}_m", "REAL NOT NULL") for a in "xyz"]
    cols += [(f"printed_{a}_m", "REAL") for a in "xyz"]  # NULL: unknown
    cols += [("platform_z_m", "REAL")]
    return cols


def _connect(path: Path, readonly: bool) -> sqlite3.Connection:
    uri = f"file:{path}?mode=ro" if readonly else f"file:{path}"
    try:
        con = sqlite3.connect(uri, uri=True, isolation_level=None, timeout=10.0)
        if not readonly:
            con.execute("PRAGMA journal_mode=WAL")
            con.execute("PRAGMA synchronous=FULL")
        return con
    except sqlite3.Error as exc:
        raise JournalError(f"journal {path}: cannot open ({exc})") from exc


def check_integrity(con: sqlite3.Connection, path: Path) -> None:
    """SQLite's ``quick_check`` of an open journal (every page and record readable, the
    b-trees well formed; O(size)); :class:`JournalCorruptError` naming what is damaged and
    what can still be read."""
    try:
        found = [str(r[0]) for r in con.execute("PRAGMA quick_check(5)").fetchall()]
    except sqlite3.DatabaseError as exc:
        found = [str(exc)]
    if found == ["ok"]:
        return
    text = " ".join("; ".join(found).split())
    raise JournalCorruptError(
        f"journal {path} is damaged (SQLite quick_check: {text[:300]}); "
        f"{_salvage(con)}: it cannot be trusted to resume or report from. Resume from an "
        f"intact copy (all three files: {path.name}, {path.name}-wal, {path.name}-shm), or "
        f"rescue what is readable with `sqlite3 {path} .recover | sqlite3 rescued.sqlite`")


def _salvage(con: sqlite3.Connection) -> str:
    """What can still be read of a damaged journal, in words: the applied rows from 0 that
    read back in order, without a gap."""
    k = 0
    try:
        for (idx,) in con.execute("SELECT idx FROM applied ORDER BY idx"):
            if idx != k:
                break
            k += 1
    except sqlite3.DatabaseError:
        pass
    return (f"set-points 0…{k - 1} read back in order" if k
            else "no applied set-point reads back")


class Journal:
    """A run's journal, open for writing. Create one with :meth:`create`, reopen it with
    :meth:`open` (for a resume); use as a context manager or :meth:`close` it.

    Every write is its own transaction, committed to disk before it returns
    (``synchronous=FULL``): a host killed at any moment leaves the journal as of its last
    completed write. Batch the applied rows (:meth:`record`): one transaction per batch.
    """

    def __init__(self, path: Path, con: sqlite3.Connection, identity: RunIdentity) -> None:
        self.path = path
        self._con = con
        self.identity = identity
        n = identity.n_tendons
        names = [c for c, _ in _columns(n)]
        self._insert = (f"INSERT INTO applied ({', '.join(names)}) "
                        f"VALUES ({', '.join('?' * len(names))})")

    @classmethod
    def create(cls, path: str | Path, identity: RunIdentity) -> Journal:
        """A new journal at ``path`` for the run ``identity`` (refused if the file exists)."""
        path = Path(path)
        if path.exists():
            raise JournalError(f"journal {path} already exists (use --resume to continue it, "
                               "or give another --journal)")
        con = _connect(path, readonly=False)
        cols = ", ".join(f"{c} {t}" for c, t in _columns(identity.n_tendons))
        with con:
            con.execute("BEGIN")
            con.execute("CREATE TABLE job (key TEXT PRIMARY KEY, value TEXT NOT NULL)")
            con.execute(f"CREATE TABLE applied ({cols})")
            con.execute("CREATE TABLE events (id INTEGER PRIMARY KEY AUTOINCREMENT, "
                        "kind TEXT NOT NULL, idx INTEGER NOT NULL, host_time_s REAL NOT NULL, "
                        "detail TEXT NOT NULL)")
            con.execute(_CONTROL_TABLE)
            meta = {**{k: str(v) for k, v in asdict(identity).items()},
                    "schema_version": str(SCHEMA_VERSION), "state": "running"}
            con.executemany("INSERT INTO job VALUES (?, ?)", meta.items())
        # the schema and the identity into the file itself at once: a copy of the .sqlite
        # alone, even after a crash, is a journal (its latest rows may be in the -wal file)
        con.execute("PRAGMA wal_checkpoint(TRUNCATE)")
        return cls(path, con, identity)

    @classmethod
    def open(cls, path: str | Path, identity: RunIdentity | None = None) -> Journal:
        """Reopen the journal at ``path``; with ``identity``, refuse one of another run,
        naming the first field that differs (:class:`JournalMismatchError`)."""
        path = Path(path)
        if not path.is_file():
            raise JournalError(f"journal {path} does not exist")
        con = _connect(path, readonly=False)
        try:
            check_integrity(con, path)
            stored = _identity(con, path)
            con.execute(_CONTROL_TABLE)
        except (JournalError, sqlite3.Error) as exc:
            con.close()
            if isinstance(exc, JournalError):
                raise
            raise JournalError(f"journal {path}: cannot open ({exc})") from exc
        if identity is not None:
            for name in RunIdentity._COMPARED:
                a, b = getattr(stored, name), getattr(identity, name)
                if a != b:
                    con.close()
                    raise JournalMismatchError(
                        f"journal {path} belongs to another job: {name} is {a!r} there, "
                        f"{b!r} now")
        return cls(path, con, stored)

    def record(self, rows: AppliedRows) -> None:
        """Append a batch of applied set-points (one transaction); their indices must follow
        the last recorded one."""
        b = len(rows.row)
        if b == 0:
            return
        last = self.last_row()
        if int(rows.row[0]) <= last:
            raise JournalError(f"journal {self.path}: set-point {int(rows.row[0])} recorded "
                               f"after {last} (applied twice?)")
        n = self.identity.n_tendons
        table = np.column_stack([
            rows.t_s, rows.host_time_s, rows.flow_lpm, rows.pressure_bar,
            np.asarray(rows.commanded_m).reshape(b, n), np.asarray(rows.measured_m).reshape(b, n),
            rows.nozzle_w]).astype(np.float64)
        if not np.all(np.isfinite(table)):
            raise JournalError(f"journal {self.path}: a non-finite value in set-points "
                               f"{int(rows.row[0])}…{int(rows.row[-1])}")
        printed = np.asarray(rows.printed_w, dtype=np.float64).reshape(b, 3)
        platform = np.asarray(rows.platform_z_m, dtype=np.float64).reshape(b)
        # column lists zipped into rows (no Python loop per value); SQLite stores a NaN as
        # NULL, which is what printed_* and platform_z_m hold where unknown
        t = table.T.tolist()
        cols = [np.asarray(rows.row, dtype=np.int64).tolist(), t[0], t[1],
                np.asarray(rows.layer, dtype=np.int64).tolist(),
                np.asarray(rows.printing, dtype=bool).astype(np.int64).tolist(), t[2], t[3],
                *t[4:], *printed.T.tolist(), platform.tolist()]
        data = list(zip(*cols, strict=True))

        def write() -> None:
            with self._con:
                self._con.execute("BEGIN")
                self._con.executemany(self._insert, data)

        self._writing(f"set-points {int(rows.row[0])}…{int(rows.row[-1])}", write)

    def _writing(self, what: str, fn: Any) -> None:
        """Run the write ``fn`` (one transaction); a failure is a :class:`JournalWriteError`
        naming the file and what was not written (the transaction rolled back)."""
        try:
            fn()
        except sqlite3.Error as exc:
            raise JournalWriteError(f"journal {self.path}: {what} could not be written "
                                    f"({exc})") from exc

    def event(self, kind: str, detail: str = "", host_time_s: float | None = None) -> None:
        """Record an event (``kind`` one of :data:`EVENT_KINDS`) at the last applied row."""
        if kind not in EVENT_KINDS:
            raise JournalError(f"journal event kind must be one of {', '.join(EVENT_KINDS)}, "
                               f"got {kind!r}")
        t = time.time() if host_time_s is None else float(host_time_s)

        def write() -> None:
            with self._con:
                self._con.execute("INSERT INTO events (kind, idx, host_time_s, detail) "
                                  "VALUES (?, ?, ?, ?)", (kind, self.last_row(), t, detail))

        self._writing(f"the event {kind}", write)

    def set_state(self, state: str) -> None:
        """Set the run's state (one of :data:`STATES`)."""
        if state not in STATES:
            raise JournalError(f"journal state must be one of {', '.join(STATES)}, "
                               f"got {state!r}")
        def write() -> None:
            with self._con:
                self._con.execute("UPDATE job SET value = ? WHERE key = 'state'", (state,))

        self._writing(f"the state {state}", write)

    def state(self) -> str:
        """The run's state as last written."""
        return str(self._con.execute("SELECT value FROM job WHERE key = 'state'").fetchone()[0])

    def _last_lengths(self, kind: str) -> tuple[int, float, F64] | None:
        """``(row, t_s, lengths (n,))`` of the last recorded set-point: ``kind`` "meas" or "cmd"."""
        cols = ", ".join(f"l_{kind}_{i + 1}_m" for i in range(self.identity.n_tendons))
        row = self._con.execute(f"SELECT idx, t_s, {cols} FROM applied ORDER BY idx DESC "
                                "LIMIT 1").fetchone()
        if row is None:
            return None
        return int(row[0]), float(row[1]), np.asarray(row[2:], dtype=np.float64)

    def last_measured(self) -> tuple[float, F64] | None:
        """``(t_s, measured lengths (n,))`` of the last recorded set-point, None when none."""
        last = self._last_lengths("meas")
        return None if last is None else (last[1], last[2])

    def last_commanded(self) -> tuple[int, F64] | None:
        """``(row, commanded lengths (n,))`` of the last recorded set-point, None when none."""
        last = self._last_lengths("cmd")
        return None if last is None else (last[0], last[2])

    def last_platform(self) -> tuple[int, float] | None:
        """``(layer, platform_z_m)`` of the last recorded set-point (``platform_z_m`` NaN for
        a fixed mount), None when none."""
        row = self._con.execute("SELECT layer, platform_z_m FROM applied ORDER BY idx DESC "
                                "LIMIT 1").fetchone()
        if row is None:
            return None
        return int(row[0]), float("nan") if row[1] is None else float(row[1])

    def set_meta(self, key: str, value: str) -> None:
        """Set a ``job`` table entry other than the identity and the state (``n_setpoints``,
        ``runner_pid``, ...)."""
        if key in (*RunIdentity._COMPARED, "schema_version", "state"):
            raise JournalError(f"journal meta key {key!r} is written by the journal itself")
        def write() -> None:
            with self._con:
                self._con.execute("INSERT OR REPLACE INTO job VALUES (?, ?)",
                                  (key, str(value)))

        self._writing(f"{key}", write)

    def meta(self) -> dict[str, str]:
        """The whole ``job`` table."""
        return dict(self._con.execute("SELECT key, value FROM job").fetchall())

    def commands(self, after_id: int) -> list[tuple[int, str]]:
        """Commands left in the ``control`` table after ``after_id``, oldest first (a
        :class:`JournalWriteError` when the file cannot be read any more)."""
        try:
            return [(int(i), str(c)) for i, c in self._con.execute(
                "SELECT id, command FROM control WHERE id > ? ORDER BY id", (after_id,))]
        except sqlite3.Error as exc:
            raise JournalWriteError(f"journal {self.path}: the control table could not be "
                                    f"read ({exc})") from exc

    def last_command_id(self) -> int:
        """The id of the newest command in the ``control`` table (0: none)."""
        (v,) = self._con.execute("SELECT MAX(id) FROM control").fetchone()
        return 0 if v is None else int(v)

    def last_row(self) -> int:
        """The last applied program row recorded, ``-1`` when none."""
        (v,) = self._con.execute("SELECT MAX(idx) FROM applied").fetchone()
        return -1 if v is None else int(v)

    def close(self) -> None:
        """Checkpoint the write-ahead log into the file (so that, after a clean close, the
        ``.sqlite`` file alone holds the whole journal) and close (everything written was on
        disk already: ``docs/runner.md``, "Journal")."""
        try:
            self._con.execute("PRAGMA wal_checkpoint(TRUNCATE)")
        except sqlite3.Error:
            pass  # a reader holds the log, or the disk is full: the -wal file keeps it
        self._con.close()

    def __enter__(self) -> Journal:
        return self

    def __exit__(self, t: type[BaseException] | None, e: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


def _identity(con: sqlite3.Connection, path: Path) -> RunIdentity:
    try:
        meta = dict(con.execute("SELECT key, value FROM job").fetchall())
    except sqlite3.Error as exc:
        raise JournalError(f"journal {path}: not a hoseprint journal ({exc})") from exc
    if meta.get("schema_version") != str(SCHEMA_VERSION):
        raise JournalError(f"journal {path}: schema_version must be {SCHEMA_VERSION}, "
                           f"got {meta.get('schema_version')!r}")
    return RunIdentity(program_sha256=meta["program_sha256"], robot_sha256=meta["robot_sha256"],
                       firmware_version=meta["firmware_version"],
                       n_tendons=int(meta["n_tendons"]), program_path=meta["program_path"])


@contextmanager
def _reading(path: Path, check: bool = True) -> Iterator[tuple[sqlite3.Connection,
                                                                RunIdentity]]:
    """A read-only connection to an existing journal (its integrity checked first, with
    ``check``) and its identity, closed after; a damaged file met while reading is a
    :class:`JournalCorruptError` too."""
    if not path.is_file():
        raise JournalError(f"journal {path} does not exist")
    con = _connect(path, readonly=True)
    try:
        if check:
            check_integrity(con, path)
        try:
            yield con, _identity(con, path)
        except sqlite3.DatabaseError as exc:
            raise JournalCorruptError(f"journal {path} is damaged ({exc}); "
                                      f"{_salvage(con)}") from exc
    finally:
        con.close()


def read_journal(path: str | Path, check: bool = True) -> JournalData:
    """Read a whole journal (read-only; works while the runner writes it), its integrity
    checked first (``check``: SQLite's ``quick_check``, O(size)).

    Raises
    ------
    JournalCorruptError
        A damaged file (what can still be read is named).

    Returns
    -------
    JournalData
        The identity, the state, every applied row (as arrays, ``printed_w`` NaN where
        unknown) and the events in order.
    """
    path = Path(path)
    with _reading(path, check) as (con, ident):
        state = str(con.execute("SELECT value FROM job WHERE key = 'state'").fetchone()[0])
        n = ident.n_tendons
        names = [c for c, _ in _columns(n)]
        raw = con.execute(f"SELECT {', '.join(names)} FROM applied ORDER BY idx").fetchall()
        ev = con.execute("SELECT kind, idx, host_time_s, detail FROM events ORDER BY id"
                         ).fetchall()
        meta = dict(con.execute("SELECT key, value FROM job").fetchall())
    a = np.array(raw, dtype=np.float64).reshape(len(raw), len(names))  # None -> nan
    col = {c: i for i, c in enumerate(names)}

    def take(*cs: str) -> F64:
        return a[:, [col[c] for c in cs]]

    rows = AppliedRows(
        row=a[:, col["idx"]].astype(np.int64), t_s=a[:, col["t_s"]],
        host_time_s=a[:, col["host_time_s"]], layer=a[:, col["layer"]].astype(np.int64),
        printing=a[:, col["printing"]].astype(bool), flow_lpm=a[:, col["flow_lpm"]],
        pressure_bar=a[:, col["pressure_bar"]],
        commanded_m=take(*(f"l_cmd_{i + 1}_m" for i in range(n))),
        measured_m=take(*(f"l_meas_{i + 1}_m" for i in range(n))),
        nozzle_w=take("nozzle_x_m", "nozzle_y_m", "nozzle_z_m"),
        printed_w=take("printed_x_m", "printed_y_m", "printed_z_m"),
        platform_z_m=a[:, col["platform_z_m"]])
    events = [Event(kind=k, row=int(i), host_time_s=float(t), detail=d) for k, i, t, d in ev]
    return JournalData(identity=ident, state=state, rows=rows, events=events, meta=meta)


def journal_status(path: str | Path, events: int = 5) -> dict[str, object]:
    """A run's state without reading its rows: the ``job`` table, the applied count and the
    last applied row (``last_index``), the last ``events`` events (each at its ``index``, the
    row), and whether a runner holds the run (its journal's lock, :mod:`~hoseprint.runner.
    locks`; the pid it wrote there, else the ``runner_pid`` it journaled): the JSON of
    ``hoseprint job status --json``, whose keys stay as they are (``integrity``: ``ok``).
    The file's integrity is checked first (:class:`JournalCorruptError`)."""
    from hoseprint.runner.locks import runner_holding

    path = Path(path)
    with _reading(path) as (con, ident):
        meta = dict(con.execute("SELECT key, value FROM job").fetchall())
        count, last = con.execute("SELECT COUNT(*), MAX(idx) FROM applied").fetchone()
        ev = con.execute("SELECT kind, idx, host_time_s, detail FROM events ORDER BY id DESC "
                         "LIMIT ?", (events,)).fetchall()
    holder = runner_holding(path)
    alive = holder is not None
    pid = str(holder) if holder else meta.get("runner_pid", "")
    return {"journal": str(path), "state": meta.get("state", ""),
            "program_path": ident.program_path, "firmware_version": ident.firmware_version,
            "n_setpoints": int(meta["n_setpoints"]) if meta.get("n_setpoints") else None,
            "applied": int(count), "last_index": -1 if last is None else int(last),
            "runner_pid": int(pid) if alive and pid.isdigit() else None,
            "runner_alive": alive, "integrity": "ok",
            "events": [{"kind": k, "index": int(i), "host_time_s": float(t), "detail": d}
                       for k, i, t, d in reversed(ev)]}


def post_command(path: str | Path, command: str) -> None:
    """Leave ``command`` (one of :data:`COMMANDS`) for the runner writing the journal at
    ``path``: the runner reads the ``control`` table at every status poll."""
    if command not in COMMANDS:
        raise JournalError(f"job command must be one of {', '.join(COMMANDS)}, got {command!r}")
    path = Path(path)
    if not path.is_file():
        raise JournalError(f"journal {path} does not exist")
    con = _connect(path, readonly=False)
    try:
        _identity(con, path)
        with con:
            con.execute(_CONTROL_TABLE)
            con.execute("INSERT INTO control (command, host_time_s) VALUES (?, ?)",
                        (command, time.time()))
    finally:
        con.close()


def rows_from_arrays(row: ArrayLike, n_tendons: int, **columns: Sequence[float] | np.ndarray
                     ) -> AppliedRows:
    """Build :class:`AppliedRows` from arrays, filling what is not given: ``printed_w`` and
    ``platform_z_m`` with NaN, ``host_time_s`` / ``pressure_bar`` / ``flow_lpm`` with 0,
    ``layer`` with 0, ``printing`` with 1 (for tools that import measurements)."""
    rows = np.asarray(row, dtype=np.int64)
    b = len(rows)
    defaults: dict[str, np.ndarray] = {
        "t_s": np.zeros(b), "host_time_s": np.zeros(b), "layer": np.zeros(b, dtype=np.int64),
        "printing": np.ones(b, dtype=bool), "flow_lpm": np.zeros(b),
        "pressure_bar": np.zeros(b), "commanded_m": np.zeros((b, n_tendons)),
        "measured_m": np.zeros((b, n_tendons)), "nozzle_w": np.zeros((b, 3)),
        "printed_w": np.full((b, 3), np.nan), "platform_z_m": np.full(b, np.nan)}
    unknown = set(columns) - set(defaults)
    if unknown:
        raise JournalError(f"applied rows: unknown columns {sorted(unknown)}; "
                           f"known: {sorted(defaults)}")
    defaults.update({k: np.asarray(v) for k, v in columns.items()})
    return AppliedRows(row=rows, **defaults)
