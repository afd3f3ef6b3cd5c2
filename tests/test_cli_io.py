"""The CLI's inputs and outputs as real processes (issue 10, item 3): ``-`` is stdin and stdout,
outputs that are not regular files are written through (a symlink stays a symlink, a FIFO gets
the bytes), an unreachable scheduler is one line and exit 2, no NaN or Infinity in JSON,
``--version``, ``-v``/``-q`` after the command, and the solvers' warnings silenced without -v."""

from __future__ import annotations

import http.server
import io
import json
import os
import socket
import socketserver
import subprocess
import sys
import tarfile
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


def formation_bytes(*args: str, timeout: float = 300) -> subprocess.CompletedProcess[bytes]:
    env = {k: v for k, v in os.environ.items() if k != "FORMATION_DASK_SCHEDULER"}
    env["PYTHONPATH"] = str(ROOT)
    return subprocess.run(
        [sys.executable, "-m", "api.cli", *args],
        capture_output=True,
        timeout=timeout,
        cwd=ROOT,
        env=env,
    )


@pytest.fixture(scope="module")
def smooth_plan(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A plan of ROTATE_CENTROID as `formation plan --out` writes it, and its request."""
    where = tmp_path_factory.mktemp("plan")
    req = write(where / "req.json", rq.ROTATE_CENTROID)
    plan = where / "plan.json"
    assert formation("plan", str(req), "--out", str(plan), "-q").returncode == 0
    return plan, req


@pytest.mark.parametrize(("gif", "magic"), [(False, b"\x89PNG\r\n\x1a\n"), (True, b"GIF8")])
def test_plot_out_dash_is_stdout(smooth_plan: tuple[Path, Path], gif: bool, magic: bytes) -> None:
    # Issue 22 item 6: `formation plot --out -` did not write to stdout.
    plan, req = smooth_plan
    extra = ["--gif", "--frames", "2"] if gif else []
    out = formation_bytes("plot", str(plan), "--request", str(req), "--out", "-", *extra)
    assert out.returncode == 0, out.stderr.decode()
    assert out.stdout.startswith(magic)
    assert b"wrote -" in out.stderr  # the message moved out of the way of the image


def test_export_out_dash_is_stdout(smooth_plan: tuple[Path, Path], tmp_path: Path) -> None:
    plan, _ = smooth_plan
    # One file (csv, json): the file itself, byte for byte what --out DIR writes.
    for fmt, name in (("csv", "samples.csv"), ("json", "trajectory.json")):
        out = formation_bytes("export", str(plan), "--format", fmt, "--out", "-")
        assert out.returncode == 0, out.stderr.decode()
        assert b"to stdout" in out.stderr
        on_disk = formation("export", str(plan), "--format", fmt, "--out", str(tmp_path / fmt))
        assert on_disk.returncode == 0, on_disk.stderr
        assert out.stdout == (tmp_path / fmt / name).read_bytes()
    # Several files (one per robot): a tar archive of them.
    out = formation_bytes("export", str(plan), "--format", "crazyswarm", "--out", "-")
    assert out.returncode == 0, out.stderr.decode()
    with tarfile.open(fileobj=io.BytesIO(out.stdout)) as tar:
        names = tar.getnames()
        assert len(names) == 5
        first = tar.extractfile(sorted(names)[0])
        assert first is not None and first.read().startswith(b"Duration")


def closed_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def test_an_unreachable_scheduler_is_one_line_and_exit_2(tmp_path: Path) -> None:
    # A closed port is refused at once; the subprocess timeout is what catches a hang (no
    # wall-clock assertion: start-up alone can take seconds on a loaded machine).
    inp = batch_input(tmp_path / "in.jsonl")
    address = f"tcp://127.0.0.1:{closed_port()}"
    out = formation(
        "batch", str(inp), "--out", str(tmp_path / "out.jsonl"), "--scheduler", address,
        timeout=60,
    )  # fmt: skip
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and address in lines[0] and lines[0].startswith("error: --scheduler")
    assert not (tmp_path / "out.jsonl").exists()


class _Silent(socketserver.BaseRequestHandler):
    def handle(self) -> None:  # accepts and never says a word
        time.sleep(30)


class _Http(http.server.BaseHTTPRequestHandler):
    def do_GET(self) -> None:  # noqa: N802 - the stdlib's name
        self.send_response(200)
        self.end_headers()

    def log_message(self, *args: Any) -> None:
        pass


@pytest.mark.parametrize(
    ("handler", "why"),
    [(_Silent, "no handshake within 10 s"), (_Http, "no handshake within 10 s")],
    ids=["silent", "http"],
)
def test_a_port_that_is_not_a_dask_scheduler_is_one_line_and_exit_2(
    tmp_path: Path, handler: type[socketserver.BaseRequestHandler], why: str
) -> None:
    # Issue 22 item 7: a silent listener hung the batch for 12.5 min, the service's own port gave
    # a traceback ("Unable to allocate 3.07 EiB"). Now a Dask handshake within 10 s, or exit 2.
    server = socketserver.ThreadingTCPServer(("127.0.0.1", 0), handler)
    server.daemon_threads = True
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        inp = batch_input(tmp_path / "in.jsonl")
        address = f"tcp://127.0.0.1:{server.server_address[1]}"
        out = formation(
            "batch", str(inp), "--out", str(tmp_path / "out.jsonl"), "--scheduler", address,
            timeout=60,
        )  # fmt: skip
    finally:
        server.shutdown()
        server.server_close()
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    assert lines[0].startswith("error: --scheduler") and address in lines[0] and why in lines[0]
    assert not (tmp_path / "out.jsonl").exists()


def test_a_port_that_sends_garbage_is_not_a_dask_scheduler(tmp_path: Path) -> None:
    class Garbage(socketserver.BaseRequestHandler):
        def handle(self) -> None:  # an HTTP reply, unasked: the 3.07 EiB frame of issue 22
            self.request.sendall(b"HTTP/1.1 400 Bad Request\r\n\r\n")

    server = socketserver.ThreadingTCPServer(("127.0.0.1", 0), Garbage)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        address = f"tcp://127.0.0.1:{server.server_address[1]}"
        out = formation(
            "batch", str(batch_input(tmp_path / "in.jsonl")), "--out", "-", "--scheduler", address,
            timeout=60,
        )  # fmt: skip
    finally:
        server.shutdown()
        server.server_close()
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [
        f"error: --scheduler: {address} is not a Dask scheduler (what it sent is not a Dask "
        "handshake)"
    ]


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


def test_a_ctrl_c_inside_an_extensions_import_is_still_one_line_and_130(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # pybind11 modules (osqp, parts of scipy) turn a KeyboardInterrupt during their
    # initialisation into ImportError("initialization failed") from it: a fresh-clone CI run
    # printed its traceback instead of "interrupted" when Ctrl-C landed during that import.
    from api.cli import main as cli

    def interrupted_import(argv: list[str] | None) -> int:
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as exc:
            raise ImportError("initialization failed") from exc

    monkeypatch.setattr(cli, "_main", interrupted_import)
    monkeypatch.setattr(cli.signal, "signal", lambda *a: None)  # keep pytest's own handler
    assert cli.main(["plan", "x.json"]) == 130
    assert capsys.readouterr().err.splitlines() == ["interrupted"]
    plain = ImportError("no module named x")
    assert not cli.caused_by_interrupt(plain)
    monkeypatch.setattr(cli, "_main", lambda argv: (_ for _ in ()).throw(plain))
    with pytest.raises(ImportError):
        cli.main(["plan", "x.json"])
