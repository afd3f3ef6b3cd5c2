"""The CLI's inputs and outputs as real processes (issue 10, item 3): ``-`` is stdin and stdout,
outputs that are not regular files are written through (a symlink stays a symlink, a FIFO gets
the bytes), an unreachable scheduler is one line and exit 2, no NaN or Infinity in JSON,
``--version``, ``-v``/``-q`` after the command, and the solvers' warnings silenced without -v."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import threading
import time
from importlib.metadata import version
from pathlib import Path
from typing import Any

import pytest

from tests import requests as rq

ROOT = Path(__file__).resolve().parents[1]
SCP = rq.request(
    {"points": [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0]]},
    {"points": [[3.0, 0.0], [2.0, 0.0], [1.0, 0.0], [0.0, 0.0]]},
    method="scp",
    assignment="keep",
    time_limit_s=10.0,
)


def formation(
    *args: str, stdin: str | None = None, cwd: Path | None = None, timeout: float = 300
) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k != "FORMATION_DASK_SCHEDULER"}
    env["PYTHONPATH"] = str(ROOT)
    return subprocess.run(
        [sys.executable, "-m", "api.cli", *args],
        input=stdin,
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=cwd or ROOT,
        env=env,
    )


def write(path: Path, data: Any) -> Path:
    path.write_text(json.dumps(data))
    return path


def batch_input(path: Path) -> Path:
    lines = [{"id": "one", **rq.EXPLICIT}, {"id": "two", **rq.ROTATE_CENTROID}]
    path.write_text("".join(json.dumps(line) + "\n" for line in lines))
    return path


def test_plan_reads_stdin_and_writes_stdout() -> None:
    out = formation("plan", "-", "--out", "-", stdin=json.dumps(rq.EXPLICIT))
    assert out.returncode == 0, out.stderr
    plan = json.loads(out.stdout)  # the plan alone: the summary line went to stderr
    assert plan["status"] == "ok"
    assert "wrote stdout" in out.stderr


def test_batch_reads_stdin_and_writes_stdout(tmp_path: Path) -> None:
    text = batch_input(tmp_path / "in.jsonl").read_text()
    out = formation("batch", "-", "--out", "-", "--workers", "1", stdin=text, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    results = [json.loads(line) for line in out.stdout.splitlines()]
    assert [r["id"] for r in results] == ["one", "two"]
    assert all(r["status"] == "ok" for r in results)
    assert "batch: 2 lines" in out.stderr
    assert list(tmp_path.iterdir()) == [tmp_path / "in.jsonl"]  # no database left behind


def test_plan_writes_through_a_symlink(tmp_path: Path) -> None:
    req = write(tmp_path / "req.json", rq.EXPLICIT)
    target, link = tmp_path / "target.json", tmp_path / "link.json"
    link.symlink_to(target)
    out = formation("plan", str(req), "--out", str(link))
    assert out.returncode == 0, out.stderr
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert json.loads(target.read_text())["status"] == "ok"


def test_batch_to_a_symlink_keeps_it_and_puts_the_database_beside_the_input(
    tmp_path: Path,
) -> None:
    inp = batch_input(tmp_path / "in.jsonl")
    target, link = tmp_path / "target.jsonl", tmp_path / "link.jsonl"
    link.symlink_to(target)
    out = formation("batch", str(inp), "--out", str(link), "--workers", "1")
    assert out.returncode == 0, out.stderr
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert [json.loads(x)["id"] for x in target.read_text().splitlines()] == ["one", "two"]
    assert (tmp_path / "in.jsonl.sqlite").exists()
    assert not (tmp_path / "link.jsonl.sqlite").exists()
    assert not (tmp_path / "target.jsonl.sqlite").exists()


def test_batch_to_a_device_keeps_it(tmp_path: Path) -> None:
    inp = batch_input(tmp_path / "in.jsonl")
    out = formation("batch", str(inp), "--out", os.devnull, "--workers", "1")
    assert out.returncode == 0, out.stderr
    assert Path(os.devnull).is_char_device()
    assert (tmp_path / "in.jsonl.sqlite").exists()


def read_fifo(path: Path, into: list[str]) -> threading.Thread:
    def read() -> None:
        with open(path, encoding="utf-8") as fh:
            into.append(fh.read())

    thread = threading.Thread(target=read, daemon=True)
    thread.start()
    return thread


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")
def test_plan_and_batch_write_through_a_fifo(tmp_path: Path) -> None:
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    req = write(tmp_path / "req.json", rq.EXPLICIT)
    got: list[str] = []
    reader = read_fifo(fifo, got)
    out = formation("plan", str(req), "--out", str(fifo))
    reader.join(timeout=60)
    assert out.returncode == 0, out.stderr
    assert json.loads(got[0])["status"] == "ok"
    assert fifo.is_fifo()

    inp = batch_input(tmp_path / "in.jsonl")
    got.clear()
    reader = read_fifo(fifo, got)
    out = formation("batch", str(inp), "--out", str(fifo), "--workers", "1")
    reader.join(timeout=60)
    assert out.returncode == 0, out.stderr
    assert [json.loads(x)["id"] for x in got[0].splitlines()] == ["one", "two"]
    assert fifo.is_fifo() and (tmp_path / "in.jsonl.sqlite").exists()


def closed_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def test_an_unreachable_scheduler_is_one_line_and_exit_2_within_10_s(tmp_path: Path) -> None:
    inp = batch_input(tmp_path / "in.jsonl")
    address = f"tcp://127.0.0.1:{closed_port()}"
    t0 = time.monotonic()
    out = formation(
        "batch", str(inp), "--out", str(tmp_path / "out.jsonl"), "--scheduler", address,
        timeout=60,
    )  # fmt: skip
    assert time.monotonic() - t0 < 10
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and address in lines[0] and lines[0].startswith("error: --scheduler")
    assert not (tmp_path / "out.jsonl").exists()


def test_validate_output_has_no_nan_or_infinity(tmp_path: Path) -> None:
    req = write(tmp_path / "req.json", rq.EXPLICIT)
    plan = tmp_path / "plan.json"
    assert formation("plan", str(req), "--out", str(plan), "-q").returncode == 0
    out = formation("validate", str(req), str(plan))
    assert out.returncode == 0, out.stderr
    assert "Infinity" not in out.stdout and "NaN" not in out.stdout
    json.loads(out.stdout, parse_constant=lambda c: pytest.fail(f"{c} in the output"))


def test_version() -> None:
    out = formation("--version")
    assert out.returncode == 0
    assert out.stdout.strip() == f"formation {version('formation-planner')}"


@pytest.mark.parametrize("flag", ["-v", "-q", "--verbose", "--quiet"])
def test_verbosity_after_the_command(tmp_path: Path, flag: str) -> None:
    req = write(tmp_path / "req.json", rq.EXPLICIT)
    out = formation("plan", str(req), flag, "--out", str(tmp_path / "plan.json"))
    assert out.returncode == 0, out.stderr
    if flag in ("-q", "--quiet"):
        assert out.stdout == "" and out.stderr == ""
    else:
        assert out.stdout.startswith("ok: ")
    both = formation("-v", "plan", str(req), "-q")
    assert both.returncode == 2 and "cannot be used together" in both.stderr


def test_no_solver_warnings_on_stderr_for_an_scp_plan_without_v(tmp_path: Path) -> None:
    req = write(tmp_path / "req.json", SCP)
    out = formation("plan", str(req), "--out", str(tmp_path / "plan.json"))
    assert out.returncode == 0, out.stderr
    assert json.loads((tmp_path / "plan.json").read_text())["solver"]["method"] == "scp"
    assert "OSQP" not in out.stderr and "Warning" not in out.stderr, out.stderr


#: A QP that OSQP cannot finish in one iteration: qpsolvers warns "OSQP exited with status ...".
_OSQP_WARNS = """
import numpy as np, qpsolvers, scipy.sparse as sp
qp = qpsolvers.Problem(sp.csc_matrix(np.eye(2)), np.ones(2), sp.csc_matrix([[1.0, 1.0]]),
                       np.array([-1.0]))
qpsolvers.solve_problem(qp, solver="osqp", max_iter=1, raise_error=False, verbose=False)
"""
_SILENCED = f"""
import multiprocessing, sys
from api.cli.main import silence_solvers
if "--quiet" in sys.argv:
    silence_solvers()
exec({_OSQP_WARNS!r})
child = multiprocessing.get_context("spawn").Process(target=exec, args=({_OSQP_WARNS!r},))
child.start()
child.join()
"""


@pytest.mark.parametrize("silenced", [False, True])
def test_the_cli_silences_osqp_here_and_in_spawned_planning_processes(silenced: bool) -> None:
    args = [sys.executable, "-c", _SILENCED, *(["--quiet"] if silenced else [])]
    out = subprocess.run(args, capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    if silenced:
        assert "OSQP" not in out.stderr, out.stderr
    else:  # without the filters the warning is there (in this process and in the child)
        assert out.stderr.count("UserWarning: OSQP exited") == 2, out.stderr
