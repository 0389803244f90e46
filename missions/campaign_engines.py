"""Where a campaign's trials run. An engine maps trial specs to rows with one trial function,
missions.campaign.run_trial(campaign, spec) -> row, so every engine gives the same rows:

    with make_engine("local", workers=2) as engine:        # or "dask", scheduler="tcp://host:8786"
        for row in engine.map(campaign, specs):            # rows as trials finish, in any order
            ...

- local: a process pool (concurrent.futures) of `workers` processes, all cores by default;
  workers = 1 runs the trials in this process.
- dask: a Dask `distributed` cluster: the scheduler at `scheduler`, or a LocalCluster of
  `workers` single-threaded worker processes started here. The campaign is sent to every worker
  once (scatter, broadcast); a task runs a few trials (at most TRIALS_PER_TASK, about eight
  tasks per worker). Needs the `cluster` extra.
Another engine (Ray, a batch queue) is a class with the same three methods.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

from missions.campaign import Campaign, TrialSpec, run_trial
from vocabulary.toml_schema import ConfigError

ENGINES = ("local", "dask")
TRIALS_PER_TASK = 8  # at most, per Dask task
CLUSTER_EXTRA = "pip install 'quatstack[cluster]'"


def available_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def _warm_up() -> None:
    """A pool worker's start: the flight stack imported once, not per trial."""
    import missions.runner  # noqa: F401


class LocalEngine:
    def __init__(self, workers: int | None = None):
        self.workers = workers or available_cores()
        self.pool: ProcessPoolExecutor | None = None

    @property
    def description(self) -> str:
        return "in this process" if self.workers == 1 else f"local process pool, {self.workers} workers"

    def __enter__(self) -> LocalEngine:
        if self.workers > 1:
            self.pool = ProcessPoolExecutor(self.workers, initializer=_warm_up)
        return self

    def __exit__(self, *exc) -> None:
        if self.pool is not None:
            self.pool.shutdown(wait=True, cancel_futures=True)
            self.pool = None

    def map(self, campaign: Campaign, specs: Sequence[TrialSpec]) -> Iterator[dict]:
        if self.pool is None:
            for spec in specs:
                yield run_trial(campaign, spec)
            return
        # a bounded window of submitted trials: a long campaign does not queue every trial up front
        pending, queue = set(), iter(specs)
        for spec in queue:
            pending.add(self.pool.submit(run_trial, campaign, spec))
            if len(pending) >= 4 * self.workers:
                break
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                spec = next(queue, None)
                if spec is not None:
                    pending.add(self.pool.submit(run_trial, campaign, spec))
                yield future.result()


class DaskEngine:
    def __init__(self, scheduler: str | None = None, workers: int | None = None):
        try:
            import distributed  # noqa: F401
        except ImportError:
            raise ConfigError(f"--engine dask needs Dask's distributed, the 'cluster' extra: {CLUSTER_EXTRA}") from None
        self.scheduler, self.workers = scheduler, workers or available_cores()
        self.cluster = self.client = None

    @property
    def description(self) -> str:
        if self.scheduler:
            return f"dask cluster at {self.scheduler}"
        return f"dask LocalCluster, {self.workers} worker processes"

    def __enter__(self) -> DaskEngine:
        from distributed import Client, LocalCluster
        if self.scheduler is None:
            self.cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1, processes=True,
                                        dashboard_address=None, silence_logs=logging.ERROR)
            self.client = Client(self.cluster)
        else:
            try:
                self.client = Client(self.scheduler, timeout="10s")
            except (OSError, TimeoutError, ValueError) as exc:
                raise ConfigError(f"--scheduler {self.scheduler}: cannot reach a Dask scheduler there: {exc}") from None
        return self

    def __exit__(self, *exc) -> None:
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()
        self.client = self.cluster = None

    def map(self, campaign: Campaign, specs: Sequence[TrialSpec]) -> Iterator[dict]:
        from distributed import as_completed
        shared = self.client.scatter(campaign, broadcast=True, hash=False)
        # a few trials per task: each task costs the scheduler and a worker's event loop time that a
        # two-core machine takes from the trials; about 8 tasks per worker still balance the load
        size = max(1, min(TRIALS_PER_TASK, len(specs) // (8 * self._worker_count())))
        batches = [specs[i:i + size] for i in range(0, len(specs), size)]
        futures = [self.client.submit(run_trials, shared, batch, pure=False,
                                      key=f"trials-{batch[0].index}-{batch[0].seed}-{len(batch)}")
                   for batch in batches]
        try:
            for future in as_completed(futures):
                rows = future.result()
                future.release()
                yield from rows
        finally:
            self.client.cancel(futures)

    def _worker_count(self) -> int:
        return max(1, len(self.client.scheduler_info().get("workers", {})))


def run_trials(campaign: Campaign, specs: Sequence[TrialSpec]) -> list[dict]:
    """One Dask task: a few trials, in order."""
    return [run_trial(campaign, spec) for spec in specs]


def make_engine(name: str, workers: int | None = None, scheduler: str | None = None):
    if name == "local":
        if scheduler is not None:
            raise ConfigError("--scheduler: only with --engine dask")
        return LocalEngine(workers)
    if name == "dask":
        return DaskEngine(scheduler, workers)
    raise ConfigError(f"--engine: {name!r} is not one of {', '.join(ENGINES)}")
