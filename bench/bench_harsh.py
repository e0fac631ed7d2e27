"""The runner on a harsh line: set-points per second at 0, 10 and 20 % of frames lost and as
many corrupted, each way (issue 18, item 9).

Run: ``.venv/bin/python bench/bench_harsh.py [--rows 10001] [--rate-hz 50] [--seeds 1]``.
Writes a program of ``--rows`` set-points at ``--rate-hz`` (the test programs' slow circle of
the tip), runs it on the in-process sim board at ``--speedup max`` behind
``FaultyLink(drop=p, corrupt=p)`` for p = 0, 0.1, 0.2, one ``run_program`` call each, and
prints a Markdown table: wall time, set-points per wall second, the link's time against the
program's (what fraction of real time the line sustains: at 1.0 a real-time run never waits),
the window's resends, the sessions (each lost link that came back starts one), and whether
the board applied every row exactly once by its own record.
"""

from __future__ import annotations

import argparse
import collections
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from hoseprint.drive.sim.board import SimBoard, SimLink
from hoseprint.drive.sim.faults import FaultSpec, FaultyLink
from hoseprint.robot import Robot
from hoseprint.runner import RunOptions, read_journal, run_program
from hoseprint.runner.check import INDEX_STRIDE
from runner_programs import circle_program


def one(path: Path, robot: Robot, p: float, seed: int, out: Path) -> dict[str, object]:
    board = SimBoard(robot)
    link = SimLink(board, "max")
    spec = FaultSpec(drop=p, corrupt=p, seed=seed)
    if spec.link_faults:
        link = FaultyLink(link, spec)  # type: ignore[assignment]
    journal = out / f"j_{p:g}_{seed}.sqlite"
    t0 = time.perf_counter()
    s = run_program(path, robot, link, journal,
                    options=RunOptions(manual_platform=False, prime=False))
    wall = time.perf_counter() - t0
    rows = [v // INDEX_STRIDE - 1 for v in board.applied if v % INDEX_STRIDE == 0 and v > 0]
    once = (sorted(rows) == list(range(s.n_setpoints)) and len(rows) == s.n_setpoints
            and max(collections.Counter(rows).values()) == 1
            and len(read_journal(journal).rows.row) == s.n_setpoints)
    return {"p": p, "seed": seed, "wall_s": wall, "rate": s.n_setpoints / wall,
            "link_s": s.link_s, "program_s": s.program_s, "sessions": s.sessions,
            "resent": s.window.get("resent", 0), "sent": s.window.get("sent", 0),
            "once": once, "faulted": board.faults != 0}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rows", type=int, default=10_001)
    ap.add_argument("--rate-hz", type=float, default=50.0)
    ap.add_argument("--seeds", type=int, default=1)
    a = ap.parse_args()
    robot = Robot.prototype()
    with tempfile.TemporaryDirectory() as d:
        out = Path(d)
        path = out / "program.csv"
        circle_program(path, robot, seconds=(a.rows - 1) / a.rate_hz, rate_hz=a.rate_hz,
                       layers=4)
        print("| faults (drop = corrupt, each way) | seed | wall s | set-points/s | link s / "
              "program s | resent / sent | sessions | each row once | board faulted after |")
        print("|---|---:|---:|---:|---:|---:|---:|---|---|")
        for p in (0.0, 0.1, 0.2):
            for seed in range(1, a.seeds + 1):
                r = one(path, robot, p, seed, out)
                print(f"| {100 * p:.0f} % | {seed} | {r['wall_s']:.1f} | {r['rate']:.0f} | "
                      f"{r['link_s'] / r['program_s']:.2f} | "
                      f"{r['resent']} / {r['sent']} | {r['sessions']} | "
                      f"{'yes' if r['once'] else 'NO'} | {'yes' if r['faulted'] else 'no'} |",
                      flush=True)


if __name__ == "__main__":
    main()
