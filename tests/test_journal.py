"""The job journal (hoseprint.runner.journal): what is written is read back, by SQLite itself
and by read_journal; a journal of another job is refused naming the field."""

from __future__ import annotations

import sqlite3

import numpy as np
import pytest

from hoseprint.runner.journal import (
    Journal,
    JournalError,
    JournalMismatchError,
    RunIdentity,
    read_journal,
    rows_from_arrays,
)

N = 6
IDENT = RunIdentity(program_sha256="ab" * 32, robot_sha256="cd" * 32, firmware_version="0.1.0",
                    n_tendons=N, program_path="out/program.csv")


def _rows(start: int, b: int, rng: np.random.Generator):
    idx = np.arange(start, start + b)
    printed = rng.normal(size=(b, 3))
    printed[::3] = np.nan  # unknown where the plant has no twin
    return rows_from_arrays(
        idx, N, t_s=idx * 0.02, host_time_s=1.7e9 + idx * 0.02, layer=idx // 10,
        printing=(idx % 4) != 0, flow_lpm=rng.uniform(2, 15, b), pressure_bar=rng.uniform(0, 9, b),
        commanded_m=rng.normal(size=(b, N)), measured_m=rng.normal(size=(b, N)),
        nozzle_w=rng.normal(size=(b, 3)), printed_w=printed, platform_z_m=np.full(b, 0.25))


def test_rows_read_back_exactly(tmp_path):
    rng = np.random.default_rng(1)
    path = tmp_path / "journal.sqlite"
    a, b = _rows(0, 50, rng), _rows(50, 30, rng)
    with Journal.create(path, IDENT) as j:
        j.record(a)
        j.record(b)
        j.event("pause", "operator")
        j.set_state("paused")
    data = read_journal(path)
    assert data.identity == IDENT and data.state == "paused" and data.last_row == 79
    for name in ("t_s", "flow_lpm", "pressure_bar", "commanded_m", "measured_m", "nozzle_w",
                 "printed_w", "platform_z_m"):
        want = np.concatenate([getattr(a, name), getattr(b, name)])
        np.testing.assert_array_equal(getattr(data.rows, name), want, err_msg=name)
    np.testing.assert_array_equal(data.rows.layer, np.arange(80) // 10)
    assert [(e.kind, e.row, e.detail) for e in data.events] == [("pause", 79, "operator")]
    # SQLite's own view: NaN printed positions are NULL, the pragmas hold
    con = sqlite3.connect(path)
    assert con.execute("SELECT COUNT(*) FROM applied WHERE printed_x_m IS NULL").fetchone()[0] \
        == len(range(0, 50, 3)) + len(range(0, 30, 3))
    assert con.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    con.close()


def test_synchronous_full_on_the_writer(tmp_path):
    with Journal.create(tmp_path / "j.sqlite", IDENT) as j:
        assert j._con.execute("PRAGMA synchronous").fetchone()[0] == 2  # FULL


def test_read_while_the_writer_is_open(tmp_path):
    path = tmp_path / "j.sqlite"
    rng = np.random.default_rng(2)
    with Journal.create(path, IDENT) as j:
        j.record(_rows(0, 10, rng))
        assert read_journal(path).last_row == 9
        j.record(_rows(10, 5, rng))
        assert read_journal(path).last_row == 14


def test_applied_twice_is_refused(tmp_path):
    rng = np.random.default_rng(3)
    with Journal.create(tmp_path / "j.sqlite", IDENT) as j:
        j.record(_rows(0, 10, rng))
        with pytest.raises(JournalError, match="set-point 5 recorded after 9"):
            j.record(_rows(5, 10, rng))


@pytest.mark.parametrize(("field", "value"), [("program_sha256", "ef" * 32),
                                              ("robot_sha256", "00" * 32),
                                              ("firmware_version", "0.2.0"), ("n_tendons", 4)])
def test_resume_of_another_job_names_the_field(tmp_path, field, value):
    path = tmp_path / "j.sqlite"
    Journal.create(path, IDENT).close()
    other = RunIdentity(**{**IDENT.__dict__, field: value})
    with pytest.raises(JournalMismatchError, match=f"{field} is .* there, .*{value}"):
        Journal.open(path, other)
    Journal.open(path, IDENT).close()  # the same job reopens


def test_bad_input(tmp_path):
    path = tmp_path / "j.sqlite"
    with Journal.create(path, IDENT) as j:
        with pytest.raises(JournalError, match=r"kind must be one of .* got 'nap'"):
            j.event("nap")
        with pytest.raises(JournalError, match=r"state must be one of .* got 'sleeping'"):
            j.set_state("sleeping")
        bad = rows_from_arrays([0, 1], N, flow_lpm=[1.0, np.nan])
        with pytest.raises(JournalError, match="non-finite value in set-points 0…1"):
            j.record(bad)
    with pytest.raises(JournalError, match="already exists"):
        Journal.create(path, IDENT)
    with pytest.raises(JournalError, match="does not exist"):
        read_journal(tmp_path / "none.sqlite")
    (tmp_path / "x.sqlite").write_bytes(b"not a database at all" * 100)
    with pytest.raises(JournalError, match=r"x\.sqlite"):
        read_journal(tmp_path / "x.sqlite")
    with pytest.raises(JournalError, match="nozzle_w has"):
        rows_from_arrays([0, 1], N, nozzle_w=np.zeros((3, 3)))


def test_control_commands_status_and_meta(tmp_path):
    import os

    from hoseprint.runner.journal import journal_status, post_command
    from hoseprint.runner.locks import RunLock

    path = tmp_path / "journal.sqlite"
    rng = np.random.default_rng(3)
    with Journal.create(path, IDENT) as j:
        assert j.last_measured() is None and j.last_command_id() == 0
        rows = _rows(0, 12, rng)
        j.record(rows)
        t, meas = j.last_measured()
        assert t == pytest.approx(11 * 0.02)
        np.testing.assert_array_equal(meas, rows.measured_m[-1])
        j.set_meta("n_setpoints", "40")
        j.set_meta("runner_pid", str(os.getpid()))
        with pytest.raises(JournalError, match="meta key 'state' is written by the journal"):
            j.set_meta("state", "done")
        post_command(path, "pause")  # another process's connection
        post_command(path, "resume")
        assert j.commands(0) == [(1, "pause"), (2, "resume")]
        assert j.commands(1) == [(2, "resume")]
        with pytest.raises(JournalError, match="job command must be one of pause, resume, "
                                               "abort, got 'stop'"):
            post_command(path, "stop")
        j.event("pause", "after 11")
        # a runner_pid journaled is no runner: the run's lock says whether one is alive
        st = journal_status(path)
        assert st["runner_alive"] is False and st["runner_pid"] is None
        lock = RunLock(path).acquire()  # what run_program holds while it runs
        try:
            st = journal_status(path)
        finally:
            lock.release()
        assert st["state"] == "running" and st["applied"] == 12 and st["last_index"] == 11
        assert st["n_setpoints"] == 40 and st["runner_alive"] is True
        assert st["runner_pid"] == os.getpid()
        assert journal_status(path)["runner_alive"] is False  # released: no runner
        assert st["events"][-1]["kind"] == "pause" and st["events"][-1]["index"] == 11
    # SQLite itself: the commands are rows of the control table
    con = sqlite3.connect(path)
    assert con.execute("SELECT command FROM control ORDER BY id").fetchall() == [
        ("pause",), ("resume",)]
    con.close()
    assert read_journal(path).meta["n_setpoints"] == "40"
    with pytest.raises(JournalError, match="does not exist"):
        post_command(tmp_path / "none.sqlite", "pause")
