"""Running a sweep on Dask: batches as tasks, results as they come, resumable, nothing lost.

The runs of a spec are grouped by their run settings (one trajectory per group) and cut into
batches; each batch is one task (``motioncard.sweep.runs.run_batch``) on a ``dask.distributed``
cluster: an embedded ``LocalCluster`` on 127.0.0.1 (one single-threaded worker process per core,
or ``workers``), or an existing scheduler at ``scheduler_address``. The embedded scheduler retries
nothing by itself (``allowed-failures`` 0), so a worker that dies fails its batch with
``KilledWorker`` at once; the batch is submitted again (at most ``MAX_BATCH_RETRIES`` times) and the
sweep reports it. Each finished batch is written to ``DIR/parts/`` at once, so an interrupted sweep
resumes where it stopped: runs whose id is in a part already are not run again. ``DIR/spec.toml``
records the spec; a directory that holds another sweep is refused.
"""

from __future__ import annotations

import contextlib
import math
import os
import secrets
import sys
import time
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator

import pyarrow as pa
import pyarrow.csv as pa_csv
import pyarrow.parquet as pq

from machine.errors import MotionCardError
from machine.model import Machine
from motioncard.sweep.runs import STATUS_OK, run_batch
from motioncard.sweep.spec import Run, SpecError, SweepSpec

DEFAULT_BATCH_RUNS = 250
MAX_BATCH_RETRIES = 3


@dataclass
class SweepOutcome:
    """What a sweep did: every run's row, how many ran now and how many were resumed, and its speed."""
    rows: list[dict[str, Any]]
    ran: int                                  # runs simulated now (not resumed)
    resumed: int                              # runs found in DIR already
    seconds: float
    axis_ticks: int
    retried_batches: list[int] = field(default_factory=list)
    workers: int = 0


def batches(runs: list[Run], batch_runs: int, workers: int) -> list[list[Run]]:
    """Runs grouped by run settings, each group cut into batches of at most ``batch_runs``, small
    enough that every worker gets work."""
    groups: dict[str, list[Run]] = defaultdict(list)
    for r in runs:
        groups[repr(sorted(r.settings.items()))].append(r)
    total = len(runs)
    size = max(1, min(batch_runs, math.ceil(total / max(1, 2 * workers)))) if total else 1
    return [g[i:i + size] for g in groups.values() for i in range(0, len(g), size)]


class ResultStore:
    """``DIR``: the spec, one parquet part per finished batch, the merged results."""

    def __init__(self, out_dir: str | Path, spec: SweepSpec):
        self.dir = Path(out_dir)
        self.parts = self.dir / "parts"
        try:
            self.parts.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise MotionCardError(f"{self.dir}: cannot create: {exc.strerror or exc}") from None
        spec_file = self.dir / "spec.toml"
        if spec_file.exists() and spec_file.read_text(encoding="utf-8") != spec.text:
            raise SpecError(f"{self.dir} holds the results of another sweep (its spec.toml differs); "
                            "give another --out or remove it")
        spec_file.write_text(spec.text, encoding="utf-8")

    def done_rows(self) -> list[dict[str, Any]]:
        """The rows already in DIR (from earlier batches or an interrupted sweep)."""
        rows = []
        for part in sorted(self.parts.glob("*.parquet")):
            try:
                rows += pq.read_table(part).to_pylist()
            except (OSError, pa.ArrowInvalid):
                part.unlink()                         # cut off by an interrupt while written: run again
        return rows

    def add(self, rows: list[dict[str, Any]]) -> None:
        """Store one batch's ``rows`` as a part file."""
        name = f"{time.time_ns()}-{os.getpid()}-{rows[0]['index']}"
        tmp = self.parts / f".{name}.tmp"
        pq.write_table(pa.Table.from_pylist(rows), tmp)
        tmp.rename(self.parts / f"{name}.parquet")    # whole parts only: a crash leaves no half file

    def write_results(self, rows: list[dict[str, Any]]) -> tuple[Path, Path]:
        """Write every row of ``rows`` to the results files; their paths."""
        table = pa.Table.from_pylist(sorted(rows, key=lambda r: r["index"]))
        pq.write_table(table, self.dir / "results.parquet")
        pa_csv.write_csv(table, self.dir / "results.csv")
        return self.dir / "results.parquet", self.dir / "results.csv"


@contextlib.contextmanager
def dask_client(workers: int | None, scheduler_address: str | None) -> Iterator[Any]:
    """A ``distributed.Client``: on the scheduler at ``scheduler_address``, or on an embedded
    LocalCluster bound to loopback with ``workers`` single-threaded worker processes."""
    import dask
    from distributed import Client, LocalCluster
    if scheduler_address:
        with Client(scheduler_address, timeout="30s") as client:
            yield client
        return
    n = workers or os.cpu_count() or 1
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                          dashboard_address=None, silence_logs=40) as cluster, Client(cluster) as client:
            yield client


def run_sweep(spec: SweepSpec, machine: Machine, out_dir: str | Path, *, workers: int | None = None,
              scheduler_address: str | None = None, batch_runs: int = DEFAULT_BATCH_RUNS,
              progress: Callable[[int, int], None] = lambda done, total: None,
              client: Any = None) -> SweepOutcome:
    """Run every run of ``spec`` that ``out_dir`` does not hold yet; return all rows (see the module)."""
    store = ResultStore(out_dir, spec)
    runs = spec.runs()
    done = store.done_rows()
    done_ids = {r["run_id"] for r in done}
    todo = [r for r in runs if r.run_id not in done_ids]
    t0 = time.perf_counter()
    outcome = SweepOutcome(rows=list(done), ran=0, resumed=len(runs) - len(todo), seconds=0.0, axis_ticks=0)
    progress(outcome.resumed, len(runs))
    if todo:
        ctx = contextlib.nullcontext(client) if client is not None else dask_client(workers, scheduler_address)
        with ctx as c:
            outcome.workers = len(c.scheduler_info()["workers"])
            _run_on(c, machine, batches(todo, batch_runs, max(outcome.workers, 1)), store, outcome,
                    lambda: progress(outcome.resumed + outcome.ran, len(runs)))
    outcome.seconds = time.perf_counter() - t0
    store.write_results(outcome.rows)
    return outcome


def _run_on(client, machine: Machine, work: list[list[Run]], store: ResultStore, outcome: SweepOutcome,
            tick: Callable[[], None]) -> None:
    from distributed import as_completed
    from distributed.scheduler import KilledWorker
    # hash=False: a key of its own per sweep. The default key is the machine's token, so a sweep right
    # after an interrupted one on the same client would scatter onto the key the first one is releasing,
    # and the scheduler cancels the new batches ("lost dependencies") or trips on the half-released task.
    base = client.scatter(machine, broadcast=True, hash=False)
    tries = [0] * len(work)
    token = secrets.token_hex(4)                   # this invocation's keys: never an earlier sweep's result
    futures = {client.submit(run_batch, base, b, pure=False, key=f"sweep-{token}-{i}-0"): i for i, b in enumerate(work)}
    pending = as_completed(list(futures))
    try:
        for fut in pending:
            i = futures.pop(fut)
            try:
                result = fut.result()
            except KilledWorker:
                tries[i] += 1
                if tries[i] > MAX_BATCH_RETRIES:
                    raise MotionCardError(f"sweep batch {i} lost its worker {tries[i]} times; giving up") from None
                outcome.retried_batches.append(i)
                print(f"motioncard sweep: the worker of batch {i} died; running the batch again", file=sys.stderr)
                again = client.submit(run_batch, base, work[i], pure=False, key=f"sweep-{token}-{i}-{tries[i]}")
                futures[again] = i
                pending.add(again)
                continue
            store.add(result["rows"])
            outcome.rows += result["rows"]
            outcome.ran += len(result["rows"])
            outcome.axis_ticks += result["axis_ticks"]
            tick()
    finally:
        client.cancel(list(futures))          # an interrupted sweep leaves nothing running


def summary(outcome: SweepOutcome, spec: SweepSpec) -> dict[str, Any]:
    """The figures of ``--json`` and ``summary.json``."""
    ok = [r for r in outcome.rows if r["status"] == STATUS_OK]
    best = min(ok, key=lambda r: r["contour_rms_mm"], default=None)
    return {"runs": len(outcome.rows), "failed": len(outcome.rows) - len(ok), "ran": outcome.ran,
            "resumed": outcome.resumed, "seconds": outcome.seconds,
            "runs_per_s": outcome.ran / outcome.seconds if outcome.seconds > 0 and outcome.ran else 0.0,
            "axis_ticks_per_s": outcome.axis_ticks / outcome.seconds if outcome.seconds > 0 else 0.0,
            "workers": outcome.workers, "retried_batches": len(outcome.retried_batches),
            "best": None if best is None else {**{k: best[k] for k in spec.swept_keys if k in best},
                                               "run_id": best["run_id"], "contour_rms_mm": best["contour_rms_mm"],
                                               "tracking_rms_mm": best["tracking_rms_mm"]}}
