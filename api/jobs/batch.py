"""``formation batch``: many requests from a JSONL file, one plan each, durable and resumable.

Each result is recorded in SQLite (:class:`api.jobs.store.ResultStore`) as it finishes, a rerun
skips what a previous run already did (and recomputes a line whose request changed), and OUT.jsonl
is rewritten from the database at the end, in input order, by the rule of :mod:`api.outfile`
(atomically for a regular file; written through for ``-``, a symlink, a device or a FIFO).

The database is ``OUT.sqlite`` beside a regular OUT; for any other OUT it is ``IN.sqlite`` beside
a regular input, and for stdin to stdout a temporary file (nothing to resume from then anyway).
"""

from __future__ import annotations

import logging
import os
import shutil
import stat
import sys
import tempfile
import time
from collections import Counter
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from api.contract import schemas as s
from api.jobs.lines import BatchItem, read_batch
from api.jobs.runners import PoolRunner, Runner, result_line
from api.jobs.store import ResultStore
from api.outfile import is_replaceable, is_stdio, open_output

log = logging.getLogger(__name__)

#: Changed lines named one by one in the log before the rest are only counted.
MAX_CHANGED_LOGGED = 20


@dataclass
class BatchSummary:
    total: int
    computed: int
    skipped: int
    counts: dict[str, int]
    elapsed_s: float
    out: str
    changed: list[str] = field(default_factory=list)

    def line(self) -> str:
        counts = ", ".join(f"{k} {v}" for k, v in sorted(self.counts.items())) or "nothing"
        return (
            f"batch: {self.total} lines ({counts}); {self.computed} computed, "
            f"{self.skipped} already done; {self.elapsed_s:.1f} s; wrote {self.out}"
        )


def write_output(
    items: Sequence[BatchItem], store: ResultStore, out_path: str | Path
) -> Counter[str]:
    """Rewrite OUT.jsonl from the store, in input order, by :func:`api.outfile.open_output`
    (atomic for a regular file; ``-`` is stdout). Returns the counts per status."""
    rows = store.results()
    counts: Counter[str] = Counter()
    with open_output(out_path) as fh:
        for item in items:
            row = rows[item.id]
            fh.write(row.result + "\n")
            counts[row.status] += 1
    return counts


def _is_regular_file(path: str | Path) -> bool:
    try:
        return not is_stdio(path) and stat.S_ISREG(os.stat(path).st_mode)
    except OSError:
        return False


def default_db_path(input_path: str | Path, out_path: str | Path) -> Path | None:
    """``OUT.sqlite`` for a regular (or new) OUT, else ``IN.sqlite`` for a regular input, else
    None (no place to keep it: a temporary database)."""
    if is_replaceable(out_path):
        return Path(f"{out_path}.sqlite")
    if _is_regular_file(input_path):
        return Path(f"{input_path}.sqlite")
    return None


@contextmanager
def _results_store(db_path: Path | None) -> Iterator[ResultStore]:
    if db_path is not None:
        yield ResultStore(db_path)
        return
    with tempfile.TemporaryDirectory(prefix="formation-batch-") as tmp:
        log.info("stdin to a non-file output: results kept in a temporary database")
        yield ResultStore(Path(tmp) / "results.sqlite")


def run_batch(
    input_path: str | Path,
    out_path: str | Path,
    *,
    db_path: str | Path | None = None,
    runner: Runner | None = None,
    progress: bool = False,
) -> BatchSummary:
    """Run every line of ``input_path`` not already in the database; write ``out_path``.

    ``-`` is stdin for ``input_path`` and stdout for ``out_path``; ``db_path`` defaults to
    :func:`default_db_path`. Raises InvalidInputError if the input cannot be read or repeats an
    id; every line's own failure is a result line instead.
    """
    t0 = time.perf_counter()
    items = read_batch(input_path)
    db = Path(db_path) if db_path is not None else default_db_path(input_path, out_path)
    with _results_store(db) as store:
        return _run(items, store, out_path, runner, progress, t0)


def _run(
    items: list[BatchItem],
    store: ResultStore,
    out_path: str | Path,
    runner: Runner | None,
    progress: bool,
    t0: float,
) -> BatchSummary:
    from tqdm import tqdm

    done = store.done_hashes()
    changed = [it for it in items if it.id in done and done[it.id] != it.input_hash]
    for it in changed[:MAX_CHANGED_LOGGED]:
        log.warning(
            "line %d (id %r) changed since its stored result; recomputing it", it.line_no, it.id
        )
    if len(changed) > MAX_CHANGED_LOGGED:
        log.warning(
            "%d more lines changed since their stored results; recomputing them",
            len(changed) - MAX_CHANGED_LOGGED,
        )
    store.forget([it.id for it in changed])
    changed_ids = {it.id for it in changed}
    todo = [it for it in items if it.id not in done or it.id in changed_ids]
    skipped = len(items) - len(todo)
    if skipped:
        log.info("%d of %d lines already done in %s", skipped, len(items), store.path)

    runner = runner or PoolRunner.local()
    screen = shutil.get_terminal_size()
    bar = tqdm(
        total=len(items),
        initial=skipped,
        unit="plan",
        disable=not progress,
        file=sys.stderr,
        # tqdm hides its bar on a terminal that reports a 0x0 size (a bare pty); shutil falls back
        ncols=screen.columns,
        nrows=screen.lines,
        smoothing=0.1,
    )
    try:
        by_id = {it.id: it for it in todo}
        jobs: list[tuple[str, s.TransformRequest]] = []
        for it in todo:
            if it.request is None:
                assert it.invalid is not None
                store.record(it.id, it.input_hash, it.line_no, result_line(it.id, it.invalid))
                bar.update()
            else:
                jobs.append((it.id, it.request))
        for item_id, result in runner.run(jobs):
            it = by_id[item_id]
            store.record(it.id, it.input_hash, it.line_no, result_line(it.id, result))
            bar.update()
    finally:
        bar.close()
        runner.close()
    counts = write_output(items, store, out_path)
    return BatchSummary(
        total=len(items),
        computed=len(todo),
        skipped=skipped,
        counts=dict(counts),
        elapsed_s=time.perf_counter() - t0,
        out="stdout" if is_stdio(out_path) else str(out_path),
        changed=sorted(changed_ids),
    )
