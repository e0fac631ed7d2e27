"""Operator habits: a rig's settings (flag > HOSEPRINT_PORT / HOSEPRINT_ROBOT > the config
file > the default), every run saying which board and robot it uses, logging (-v, -q, the
run's log beside its journal), the exit codes, shell completion, and ``hoseprint doctor``.

What a setting changes is checked by what the command does with it (a robot file whose
travel refuses a jog the prototype allows, a port that does not exist), the log against the
journal read with SQLite, the completion by bash itself.
"""

from __future__ import annotations

import json
import os
import re
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from hoseprint.cli import main
from hoseprint.cli.doctor import _serial_port, can_read_write
from hoseprint.robot import Robot
from hoseprint.runner import read_journal

sys.path.insert(0, str(Path(__file__).parent))
from rigs import firmware_version, hoseprint, virtual_rig
from runner_programs import circle_program

FAST = ("--speedup", "max")


def _short_travel_robot(path: Path) -> Path:
    """The prototype with 0.2 m of pay-out instead of 0.3 m: a jog of +0.25 m is refused."""
    d = Robot.prototype().to_dict()
    d["drive"] = {**d["drive"], "travel_max_m": 0.2}
    Robot.from_dict(d).to_file(path)
    return path


@pytest.fixture
def config(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    path = tmp_path / "cfg" / "config.toml"
    path.parent.mkdir()
    monkeypatch.setenv("HOSEPRINT_CONFIG", str(path))
    return path


def _jog(capsys: pytest.CaptureFixture[str], *extra: str) -> tuple[int, str]:
    code = main(["drive", "jog", "1", "0.25", *FAST, *extra])
    return code, capsys.readouterr().err


def test_settings_precedence_flag_env_config_default(
        tmp_path: Path, config: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    _short_travel_robot(config.parent / "rig.toml")
    refused = "tendon 1: length 0.95 m is outside its travel [0.1, 0.9] m"
    # the default: the prototype, whose 0.3 m of travel allows the jog
    config.write_text("")
    assert _jog(capsys)[0] == 0
    # the config file's robot, relative to the config file's folder
    config.write_text('robot = "rig.toml"\n')
    code, err = _jog(capsys)
    assert code == 2 and refused in err
    # the environment over the config file
    monkeypatch.setenv("HOSEPRINT_ROBOT", str(tmp_path / "missing.toml"))
    code, err = _jog(capsys)
    assert code == 2 and "missing.toml' does not exist" in err
    # the flag over both
    code, _ = _jog(capsys, "--robot", str(_short_travel_robot(tmp_path / "flag.toml")))
    assert code == 2
    monkeypatch.delenv("HOSEPRINT_ROBOT")
    # the port the same way: config, then env, then the flag
    config.write_text(f'port = "{tmp_path / "cfg-tty"}"\n')
    assert main(["drive", "status"]) == 1
    assert "cfg-tty: cannot open it" in capsys.readouterr().err
    monkeypatch.setenv("HOSEPRINT_PORT", "sim")
    assert main(["drive", "status", "--json"]) == 0
    capsys.readouterr()
    assert main(["drive", "status", "--port", str(tmp_path / "flag-tty")]) == 1
    assert "flag-tty: cannot open it" in capsys.readouterr().err
    # the text report names the board and the robot and where each came from
    monkeypatch.setenv("HOSEPRINT_PORT", "sim")
    config.write_text('robot = "rig.toml"\n')
    assert main(["drive", "status", *FAST]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert first == (f"board sim (from HOSEPRINT_PORT), the in-process sim board; robot "
                     f"{(config.parent / 'rig.toml').resolve()} (from the config file "
                     f"{config})")


def test_config_file_errors_are_one_line_usage_errors(
        config: Path, capsys: pytest.CaptureFixture[str]) -> None:
    config.write_text('port = "/dev/ttyACM0"\nbaud = 9600\n')
    assert main(["drive", "status"]) == 2
    err = capsys.readouterr().err
    assert err == (f"hoseprint drive: error: config file {config}: unknown key 'baud' "
                   f"(allowed: port, robot)\n")
    config.write_text("port = 3\n")
    assert main(["drive", "status"]) == 2
    assert "port must be a non-empty string, got 3" in capsys.readouterr().err
    config.unlink()
    assert main(["drive", "status"]) == 2
    assert "HOSEPRINT_CONFIG names the config file" in capsys.readouterr().err
    assert main(["ik", "0", "0", "0", "0"]) == 2  # every command with --robot reads it


def _program(tmp_path: Path) -> Path:
    circle_program(tmp_path / "program.csv", Robot.prototype(), seconds=3.0, layers=1)
    return tmp_path / "program.csv"


def _journal_events(journal: Path) -> list[str]:
    con = sqlite3.connect(journal)
    try:
        return [k for (k,) in con.execute("SELECT kind FROM events ORDER BY id")]
    finally:
        con.close()


def test_a_run_says_its_board_and_robot_and_logs_beside_its_journal(
        tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    prog = _program(tmp_path)
    monkeypatch.setenv("HOSEPRINT_PORT", "sim")
    assert main(["run", str(prog), *FAST, "--no-prime"]) == 0
    err = capsys.readouterr().err
    assert ("hoseprint run: board sim (from HOSEPRINT_PORT), the in-process sim board; robot "
            "the prototype (the default: no --robot, HOSEPRINT_ROBOT or config robot)") in err
    log = (tmp_path / "journal.log").read_text().splitlines()
    assert "hoseprint.cli: run " in log[0] and "board sim (from HOSEPRINT_PORT)" in log[0]
    logged = [m.group(1) for line in log
              if (m := re.search(r"INFO hoseprint\.runner: (\w+) after row", line))]
    assert logged == _journal_events(tmp_path / "journal.sqlite")  # every event, in order
    assert logged[0] == "start" and logged[-1] == "done"
    fw = read_journal(tmp_path / "journal.sqlite").identity.firmware_version
    assert fw == firmware_version()
    assert any(f"INFO hoseprint.drive: HELLO: firmware {fw}" in line for line in log)
    # -q: nothing on stderr for a run that went well, and the log file all the same
    assert main(["-q", "run", str(prog), *FAST, "--no-prime", "--journal",
                 str(tmp_path / "quiet.sqlite")]) == 0
    assert capsys.readouterr().err == ""
    assert "state done" in (tmp_path / "quiet.log").read_text()
    # -v: the library's INFO on stderr too
    assert main(["drive", "status", *FAST, "-v"]) == 0
    assert f"hoseprint.drive INFO: HELLO: firmware {fw}" in capsys.readouterr().err


def test_exit_codes_0_1_2_3(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    prog = _program(tmp_path)
    journal = tmp_path / "journal.sqlite"
    # 3: a faulted run that can be resumed (the loop current lost at 1 s)
    assert main(["run", str(prog), *FAST, "--no-prime", "--faults",
                 "signal_loss_at_s=1"]) == 3
    err = capsys.readouterr().err
    assert "PRESSURE_SIGNAL" in err and "--resume" in err
    # 2: usage (the journal exists and no --resume), before the board is touched
    assert main(["run", str(prog), *FAST, "--no-prime"]) == 2
    assert "already exists" in capsys.readouterr().err
    # 0: resumed to the end
    assert main(["run", str(prog), *FAST, "--resume", "--clear", "--journal",
                 str(journal)]) == 0
    capsys.readouterr()
    # 1: a run-time error (no board there)
    assert main(["drive", "status", "--port", str(tmp_path / "nothing")]) == 1
    # 2: argparse's own usage errors
    with pytest.raises(SystemExit) as e:
        main(["run"])
    assert e.value.code == 2
    help_text = subprocess.run([sys.executable, "-m", "hoseprint.cli", "--help"],
                               capture_output=True, text=True).stdout
    for line in ("0    done", "1    a run-time error", "2    usage",
                 "3    a run stopped (aborted) or faulted that can be resumed"):
        assert line in help_text


def test_bash_completion_is_generated_from_the_parser(tmp_path: Path) -> None:
    script = subprocess.run([sys.executable, "-m", "hoseprint.cli", "completion", "bash"],
                            capture_output=True, text=True, check=True).stdout
    path = tmp_path / "hoseprint.bash"
    path.write_text(script)
    func = re.search(r"complete .*-F (\S+) hoseprint", script)
    assert func, script[-500:]

    def complete(*words: str) -> list[str]:
        line = " ".join(("hoseprint", *words))
        cmd = (f"source {path}; COMP_WORDS=(hoseprint {' '.join(words)}); "
               f"COMP_CWORD={len(words)}; COMP_LINE='{line}'; COMP_POINT={len(line)}; "
               f"{func.group(1)} hoseprint '{words[-1]}' '{(('hoseprint',) + words)[-2]}'; "
               f"printf '%s\\n' \"${{COMPREPLY[@]}}\"")
        r = subprocess.run(["bash", "-c", cmd], capture_output=True, text=True, check=True)
        return r.stdout.split()

    assert {"drive", "doctor"} <= set(complete("d"))
    assert "serve" in complete("sim", "")
    assert {"--port", "--plant"} <= set(complete("run", "x.csv", "--p"))


def test_can_read_write_follows_the_mode_bits(tmp_path: Path) -> None:
    f = tmp_path / "dev"
    f.write_text("")
    os.chmod(f, 0o620)  # a tty's mode: owner rw, group w
    st = os.stat(f)
    assert can_read_write(st, 0, set())  # root
    assert can_read_write(st, st.st_uid, set())  # the owner
    assert not can_read_write(st, st.st_uid + 1, {st.st_gid})  # the group may only write
    os.chmod(f, 0o660)
    st = os.stat(f)
    assert can_read_write(st, st.st_uid + 1, {st.st_gid})  # in the group (dialout)
    assert not can_read_write(st, st.st_uid + 1, {st.st_gid + 1})  # not in it
    c = _serial_port(str(f))
    assert c.status == "FAIL" and "not a serial device" in c.detail
    c = _serial_port(str(tmp_path / "ttyACM9"))
    assert c.status == "FAIL" and "does not exist: is the board plugged in" in c.detail


def test_doctor_on_the_sim_board(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["doctor", "--json"]) == 0
    checks = {c["name"]: c for c in json.loads(capsys.readouterr().out)}
    fw = firmware_version()
    assert checks["C core"]["status"] == "ok" and f"firmware {fw}" in checks["C core"]["detail"]
    assert checks["board"]["status"] == "ok"
    assert f"sim: firmware {fw}" in checks["board"]["detail"]
    assert "not configured yet" in checks["board"]["detail"]  # a fresh in-process board
    assert "serial port" not in checks  # nothing to check on --port sim


@pytest.mark.slow
def test_doctor_on_the_virtual_rig(tmp_path: Path) -> None:
    other = _short_travel_robot(tmp_path / "other.toml")
    with virtual_rig() as rig:
        assert hoseprint("drive", "status", "--port", rig.path).returncode == 0  # configures
        r = hoseprint("doctor", "--port", rig.path, "--json")
        assert r.returncode == 0, r.stdout + r.stderr
        checks = {c["name"]: c for c in json.loads(r.stdout)}
        assert checks["serial port"]["status"] == "ok"
        assert "configured for this robot" in checks["board"]["detail"]
        r = hoseprint("doctor", "--port", rig.path, "--robot", str(other))
        assert r.returncode == 1
        board = next(line for line in r.stdout.splitlines() if line.split()[1] == "board")
        assert board.startswith("FAIL") and "configured for another robot" in board
        assert rig.state()["resets"] == 1  # the doctor changed nothing on the board
