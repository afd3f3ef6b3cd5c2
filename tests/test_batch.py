"""``formation batch``: real subprocesses, a SIGKILL halfway and a restart, a Dask LocalCluster,
and the lines that fail. Plans are compared per id after dropping timing fields."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from api.contract.convert import parse_request
from api.jobs import batch, lines, runners
from api.jobs.store import ResultStore

ROOT = Path(__file__).resolve().parents[1]
INVALID_IDS = {"6", "bad-n", "24"}  # 6: not JSON; 24: its id is not a string
INFEASIBLE_ID = "blocked"


def small_requests(count: int = 40) -> list[dict[str, Any]]:
    """Small, quick, varied requests: Möbius circle->line, elementary rotations (about the
    centroid and about a robot), polygon->polygon and a few macroscopic ones, n = 4..8."""
    out: list[dict[str, Any]] = []
    for k in range(count):
        n = 4 + k % 5
        start = {"polygon": {"n": n, "radius": 1.0, "orientation_deg": 5.0 * k}}
        kind = k % 5
        if kind == 0:
            target: dict[str, Any] = {"mobius": {"map": "circle_to_line", "variant": "exact"}}
        elif kind == 1:
            target = {"elementary": {"rotate_deg": 15.0 + 5 * k}}
        elif kind == 2:
            target = {"elementary": {"rotate_deg": -20.0 - k, "about": k % n}}
        elif kind == 3:
            target = {"polygon": {"n": n, "radius": 1.5, "orientation_deg": 10.0 * k}}
        else:
            target = {"macroscopic": {"shaping_radii": [1.5, 0.0]}}
        out.append(
            {"id": f"r{k:02d}", "start": start, "target": target, "planner": {"time_limit_s": 2.0}}
        )
    return out


def _rect(x0: float, y0: float, x1: float, y1: float) -> dict[str, Any]:
    return {"polygon": [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]}


def batch_lines() -> list[str]:
    """~40 lines: requests, three invalid lines, one infeasible request, one blank line."""
    lines = [json.dumps(r) for r in small_requests(36)]
    lines.insert(5, '{"id": "bad-json", "start": ')
    lines.insert(11, json.dumps({"id": "bad-n", "start": {"polygon": {"n": 1, "radius": 1.0}},
                                 "target": {"elementary": {"rotate_deg": 10}}}))  # fmt: skip
    lines.insert(17, "")
    lines.insert(23, json.dumps({"id": 7, "start": {"polygon": {"n": 4, "radius": 1.0}},
                                 "target": {"elementary": {"rotate_deg": 10}}}))  # fmt: skip
    blocked = {
        "id": INFEASIBLE_ID,
        "start": {"points": [[0.0, 0.0], [0.0, 1.0]]},
        "target": {"points": [[2.0, 0.0], [2.0, 1.0]]},
        "obstacles": [_rect(1.8, -0.2, 2.2, 0.2)],
        "planner": {"time_limit_s": 1.0},
    }
    lines.insert(30, json.dumps(blocked))
    lines.append(
        json.dumps(
            {
                "start": {"polygon": {"n": 5, "radius": 1.0}},
                "target": {"elementary": {"rotate_deg": 45}},
            }
        )
    )  # fmt: skip (no id)
    return lines


def line_ids(lines: list[str]) -> list[str]:
    """The id of every non-blank line: its "id" if a string, else its 1-based line number."""
    ids = []
    for n, text in enumerate(lines, start=1):
        if not text.strip():
            continue
        try:
            value = json.loads(text).get("id")
        except json.JSONDecodeError:
            value = None
        ids.append(value if isinstance(value, str) else str(n))
    return ids


TIMING_KEYS = {"elapsed", "elapsed_s", "wall_time_s"}


def normalise(value: Any) -> Any:
    """``value`` without timing fields (``*_time_s``, ``elapsed*``), for comparing plans."""
    if isinstance(value, dict):
        return {
            k: normalise(v)
            for k, v in value.items()
            if not (k.endswith("_time_s") or k.startswith("elapsed") or k in TIMING_KEYS)
        }
    if isinstance(value, list):
        return [normalise(v) for v in value]
    return value


def read_results(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


#: What an ok plan must repeat exactly whatever the machine's load: the curve optimiser is
#: anytime (it improves a smooth plan on the time left, docs/model.md section 6.5), so a curve
#: it improved may differ between runs; its goals, assignment, checks and status may not.
REPEATED = ("id", "status", "reason", "field", "case", "goals", "assignment")


def by_id(results: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for r in results:
        assert r["id"] not in out, f"id {r['id']} twice"
        if r["status"] == "ok":
            out[r["id"]] = {
                **{k: r.get(k) for k in REPEATED},
                "certified": r["certificate"]["ok"],
                "validated": r["validation"]["ok"],
            }
        else:
            out[r["id"]] = normalise(r)
    return out


def descendants(pid: int) -> set[int]:
    """Every live process below ``pid`` (its forkserver, the pool workers under it, ...)."""
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            ppid = int(stat.rsplit(")", 1)[1].split()[1])
            children.setdefault(ppid, []).append(int(entry.name))
    out: set[int] = set()
    todo = [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            if child not in out:
                out.add(child)
                todo.append(child)
    return out


def alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def batch_command(inp: Path, out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "api.cli", "batch", str(inp), "--out", str(out), *extra]


def run_cli(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        list(args), cwd=ROOT, capture_output=True, text=True, timeout=120, env=env
    )


def _clean_env() -> dict[str, str]:
    env = dict(os.environ)
    env.pop(runners.SCHEDULER_ENV, None)
    return env


@pytest.fixture(scope="module")
def batch_input(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[str]]:
    lines = batch_lines()
    path = tmp_path_factory.mktemp("batch") / "in.jsonl"
    path.write_text("\n".join(lines) + "\n")
    return path, lines


@pytest.fixture(scope="module")
def reference(
    batch_input: tuple[Path, list[str]], tmp_path_factory: pytest.TempPathFactory
) -> dict[str, Any]:
    """The results of one uninterrupted local run (2 workers)."""
    inp, _ = batch_input
    out = tmp_path_factory.mktemp("ref") / "out.jsonl"
    proc = run_cli(*batch_command(inp, out, "--workers", "2"), env=_clean_env())
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("batch: ")
    return {"results": read_results(out), "stdout": proc.stdout, "stderr": proc.stderr}


def test_uninterrupted_run_has_one_result_per_line_in_input_order(
    batch_input: tuple[Path, list[str]], reference: dict[str, Any]
) -> None:
    _, lines = batch_input
    results = reference["results"]
    assert [r["id"] for r in results] == line_ids(lines)
    statuses = {r["id"]: r["status"] for r in results}
    assert statuses[INFEASIBLE_ID] == "infeasible"
    assert {i for i, s in statuses.items() if s == "invalid"} == INVALID_IDS
    assert sum(s == "ok" for s in statuses.values()) == len(results) - 4
    # the summary counts every status; no progress bar when stderr is not a terminal
    assert "infeasible 1" in reference["stdout"] and "invalid 3" in reference["stdout"]
    assert "plan/s" not in reference["stderr"] and "%|" not in reference["stderr"]


def test_failing_lines_become_results_with_status_and_reason(reference: dict[str, Any]) -> None:
    results = {r["id"]: r for r in reference["results"]}
    assert results["6"]["field"] == "line" and "JSON" in results["6"]["reason"]
    assert results["bad-n"]["field"] == "start.polygon.n"
    assert "start.polygon.n" in results["bad-n"]["reason"]
    # a non-string id is invalid and takes its line number as id
    assert results["24"]["field"] == "id" and results["24"]["status"] == "invalid"
    assert results[INFEASIBLE_ID]["reason"]


def test_sigkill_halfway_then_restart_loses_and_repeats_nothing(
    batch_input: tuple[Path, list[str]], reference: dict[str, Any], tmp_path: Path
) -> None:
    inp, lines = batch_input
    out = tmp_path / "out.jsonl"
    db = Path(str(out) + ".sqlite")
    total = len(line_ids(lines))
    cmd = batch_command(inp, out, "--workers", "1")
    proc = subprocess.Popen(cmd, cwd=ROOT, env=_clean_env(), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)  # fmt: skip
    rows = 0
    deadline = time.monotonic() + 60
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if db.exists():
                try:
                    with sqlite3.connect(db, timeout=1) as conn:
                        rows = conn.execute("SELECT COUNT(*) FROM results").fetchone()[0]
                except sqlite3.OperationalError:
                    rows = 0  # the table is not created yet
                if rows >= total // 2:
                    break
            time.sleep(0.005)
        assert proc.poll() is None, "the batch finished before it could be killed"
        below = descendants(proc.pid)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    # the pool's workers (and the forkserver they hold open) exit with the batch, not linger
    deadline = time.monotonic() + 10
    while any(alive(p) for p in below) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not [p for p in below if alive(p)], "processes left behind by the killed batch"
    killed_at = ResultStore(db).count()
    assert 0 < killed_at < total
    assert not out.exists()  # OUT.jsonl is only ever written whole, at the end

    again = run_cli(*cmd, env=_clean_env())
    assert again.returncode == 0, again.stderr
    assert f"{total - killed_at} computed, {killed_at} already done" in again.stdout
    results = read_results(out)
    assert [r["id"] for r in results] == line_ids(lines)
    assert ResultStore(db).count() == total
    assert by_id(results) == by_id(reference["results"])


@pytest.mark.parametrize("after_s", [0.3, 1.5, 3.0])
def test_ctrl_c_in_the_first_seconds_is_one_line_and_130_and_the_rerun_resumes(
    batch_input: tuple[Path, list[str]], reference: dict[str, Any], tmp_path: Path, after_s: float
) -> None:
    # Issue 22 item 10: Ctrl-C in the first seconds printed about 86 lines of tracebacks (the
    # command's imports, and planning processes still starting). A terminal's Ctrl-C is SIGINT
    # to the whole foreground process group: the batch, its pool and their workers.
    inp, lines = batch_input
    out = tmp_path / "out.jsonl"
    cmd = batch_command(inp, out, "--workers", "2")
    proc = subprocess.Popen(
        cmd, cwd=ROOT, env=_clean_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        start_new_session=True,  # its own group, as a shell gives a foreground job
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )  # fmt: skip
    time.sleep(after_s)
    os.killpg(proc.pid, signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    # A very fast machine finishes first: exit 0, or, when the signal lands while the interpreter
    # is already exiting (its handlers are reset then), a silent SIGINT death after every result
    # was written. Either way there was nothing left to interrupt.
    finished = out.exists() and len(read_results(out)) == len(lines)
    if proc.returncode == 0 or (finished and not stderr.strip()):
        pytest.skip("the batch finished before the interrupt")
    err = stderr.decode()
    # One line from the command, from every process: a planning process respawned at that
    # moment (after a timed-out line) once printed a bare "Traceback" header of its own, before
    # respawned workers started with SIGINT blocked (api/pipeline/pool.py).
    assert err.splitlines()[-1:] == ["interrupted"], err
    assert "KeyboardInterrupt" not in err and len(err.splitlines()) <= 2, err
    assert proc.returncode == 130
    assert stdout == b""
    assert not out.exists()
    # Resuming is as it was: the same command finishes the rest, with the same results.
    again = run_cli(*cmd, env=_clean_env())
    assert again.returncode == 0, again.stderr
    results = read_results(out)
    assert [r["id"] for r in results] == line_ids(lines)
    assert by_id(results) == by_id(reference["results"])


def test_same_plans_on_a_dask_cluster(
    batch_input: tuple[Path, list[str]], reference: dict[str, Any], tmp_path: Path
) -> None:
    from dask.distributed import LocalCluster

    inp, _ = batch_input
    out = tmp_path / "dask.jsonl"
    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        proc = run_cli(
            *batch_command(inp, out, "--scheduler", cluster.scheduler_address), env=_clean_env()
        )
    assert proc.returncode == 0, proc.stderr
    assert by_id(read_results(out)) == by_id(reference["results"])


def test_rerun_skips_done_lines_and_recomputes_a_changed_one(tmp_path: Path) -> None:
    requests = small_requests(4)
    inp = tmp_path / "in.jsonl"
    out = tmp_path / "out.jsonl"
    inp.write_text("\n".join(json.dumps(r) for r in requests) + "\n")
    first = batch.run_batch(inp, out, runner=runners.PoolRunner.local(1))
    assert first.computed == 4 and first.skipped == 0

    requests[2]["target"] = {"elementary": {"rotate_deg": 77.0}}
    inp.write_text("\n".join(json.dumps(r) for r in requests) + "\n")
    proc = run_cli(*batch_command(inp, out, "--workers", "1"), env=_clean_env())
    assert proc.returncode == 0, proc.stderr
    assert "1 computed, 3 already done" in proc.stdout
    assert "line 3 (id 'r02') changed" in proc.stderr
    results = read_results(out)
    assert [r["id"] for r in results] == ["r00", "r01", "r02", "r03"]
    assert ResultStore(Path(str(out) + ".sqlite")).count() == 4


def test_duplicate_id_is_an_error_naming_the_line(tmp_path: Path) -> None:
    requests = small_requests(3)
    requests[2]["id"] = requests[0]["id"]
    inp = tmp_path / "in.jsonl"
    inp.write_text("\n".join(json.dumps(r) for r in requests) + "\n")
    proc = run_cli(*batch_command(inp, tmp_path / "out.jsonl"), env=_clean_env())
    assert proc.returncode == 2
    assert "line 3" in proc.stderr and "duplicate id 'r00'" in proc.stderr
    assert "already used by line 1" in proc.stderr
    assert not (tmp_path / "out.jsonl").exists()


def test_a_bug_in_one_line_is_an_error_result_with_a_logged_id(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    import api.pipeline.run

    def broken(request: Any) -> Any:
        raise RuntimeError("solver exploded")

    monkeypatch.setattr(api.pipeline.run, "plan", broken)
    request = {k: v for k, v in small_requests(1)[0].items() if k != "id"}
    with caplog.at_level("ERROR"):
        result = api.pipeline.run.plan_line(parse_request(request))
    assert result.status == "error"
    assert result.reason is not None and "error id" in result.reason
    assert any("RuntimeError" in str(r.exc_info) for r in caplog.records)


def test_parse_line_names_the_field() -> None:
    item = lines.parse_line('{"start": {"polygon": {"n": 3, "radius": -1}}, "target": {}}', 9)
    assert item.id == "9" and item.request is None
    assert item.invalid is not None and item.invalid.field == "start.polygon.radius"
    assert item.invalid.status == "invalid"
    ok = lines.parse_line(json.dumps(small_requests(1)[0]), 1)
    assert ok.id == "r00" and ok.invalid is None and ok.request is not None


def test_progress_bar_with_rate_and_eta_on_a_terminal(tmp_path: Path) -> None:
    import pty

    inp = tmp_path / "in.jsonl"
    inp.write_text("\n".join(json.dumps(r) for r in small_requests(6)) + "\n")
    controller, terminal = pty.openpty()  # a bare pty: it reports a 0x0 window
    proc = subprocess.Popen(
        batch_command(inp, tmp_path / "out.jsonl", "--workers", "1"),
        cwd=ROOT, env=_clean_env(), stdout=subprocess.PIPE, stderr=terminal,
    )  # fmt: skip
    os.close(terminal)
    seen = b""
    while True:
        try:
            chunk = os.read(controller, 4096)
        except OSError:  # the child closed the terminal
            break
        if not chunk:
            break
        seen += chunk
    assert proc.wait(timeout=60) == 0
    os.close(controller)
    text = seen.decode(errors="replace")
    assert "6/6" in text and "plan/s" in text and "<" in text  # count, rate, elapsed<remaining


def test_scheduler_from_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(runners.SCHEDULER_ENV, "tcp://127.0.0.1:8786")
    runner = runners.make_runner(workers=3)
    assert isinstance(runner, runners.DaskRunner) and runner.address == "tcp://127.0.0.1:8786"
    assert isinstance(runners.make_runner(2, scheduler=""), runners.DaskRunner)  # env applies
    monkeypatch.delenv(runners.SCHEDULER_ENV)
    local = runners.make_runner(workers=3)
    assert isinstance(local, runners.PoolRunner) and local.pool.size == 3
    local.close()
