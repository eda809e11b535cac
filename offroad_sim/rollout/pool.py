"""The worker pool for campaigns and suites: jobs in spawned processes (or Ray tasks), results as
they finish, dead workers retried.

Every job runs in a worker process with the same settings (one llvmpipe thread, one torch and ONNX
Runtime thread), whether there is one worker or many, locally or on Ray. Results therefore do not
depend on the pool. ``fn`` must be a module-level function (it is pickled by reference) that returns
a picklable result. An exception inside ``fn`` becomes an error result ``{"error": "..."}``, and so
does a job whose worker died more than ``retries`` times. Nothing is dropped.

Workers start with ``spawn``: Mesa's render threads do not survive a fork.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp
import os
import resource
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from tqdm import tqdm

from offroad_sim.errors import InputError

BACKENDS = ("local", "ray")
WORKER_ENV = {"LP_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}


def cpu_seconds() -> float:
    """CPU seconds [s] (user + system) of this process and of its finished child processes: a local
    pool's workers count once the pool has shut down (it joins them). Ray tasks run outside this
    process tree and do not count."""
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


class RunCost:
    """The cost of a resumable run: what earlier runs into its folder cost plus this one so far.

    Args:
        wall_s, cpu_s: the earlier runs' wall and CPU time [s]; ``cpu_s`` None where one of them
            kept no CPU time (the total is then unknown, not an undercount).
    """

    def __init__(self, wall_s: float = 0.0, cpu_s: float | None = 0.0) -> None:
        self.wall_s, self.cpu_s = wall_s, cpu_s
        self._t0, self._c0 = time.time(), cpu_seconds()

    def totals(self) -> dict[str, float | None]:
        """``{"wall_s", "cpu_s"}`` up to now [s]."""
        cpu = None if self.cpu_s is None else self.cpu_s + cpu_seconds() - self._c0
        return {"wall_s": self.wall_s + time.time() - self._t0, "cpu_s": cpu}


def _init_worker() -> None:
    os.environ.update(WORKER_ENV)
    import torch

    torch.set_num_threads(1)


def _call(fn: Callable[[Any], Any], job: Any) -> Any:
    try:
        return fn(job)
    except Exception as err:  # the job's own failure: recorded, never dropped
        return {"error": f"{type(err).__name__}: {err}", "traceback": traceback.format_exc(limit=8)}


def _ray_call(fn: Callable[[Any], Any], job: Any) -> Any:
    _init_worker()
    return _call(fn, job)


def run_jobs(
    fn: Callable[[Any], Any],
    jobs: Sequence[Any],
    *,
    workers: int = 1,
    backend: str = "local",
    ray_address: str | None = None,
    retries: int = 2,
    progress: bool = True,
    desc: str = "episodes",
    unit: str = "episode",
) -> Iterator[tuple[int, Any]]:
    """Yields ``(index into jobs, result)`` as jobs finish, in completion order.

    Raises:
        InputError: an unknown backend or a worker count below 1.
    """
    if backend not in BACKENDS:
        raise InputError(f"--backend: {backend!r} is not allowed; allowed: {', '.join(BACKENDS)}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InputError(f"--workers: expected a whole number >= 1, got {workers!r}")
    bar = tqdm(total=len(jobs), desc=desc, unit=unit, disable=not progress)
    try:
        run = _run_ray if backend == "ray" else _run_local
        for index, result in run(fn, jobs, workers, retries, ray_address):
            bar.update(1)
            yield index, result
    finally:
        bar.close()


def _run_local(fn, jobs, workers, retries, _address) -> Iterator[tuple[int, Any]]:
    pending = dict(enumerate(jobs))
    attempts = dict.fromkeys(pending, 0)
    context = mp.get_context("spawn")
    while pending:
        pool = cf.ProcessPoolExecutor(
            max_workers=min(workers, len(pending)), mp_context=context, initializer=_init_worker
        )
        broken = False
        try:
            futures = {pool.submit(_call, fn, job): i for i, job in pending.items()}
            for future in cf.as_completed(futures):
                i = futures[future]
                try:
                    result = future.result()
                except BrokenProcessPool:  # a worker died (killed, out of memory, crashed in C)
                    broken = True
                    continue
                del pending[i]
                yield i, result
        finally:
            pool.shutdown(wait=not broken, cancel_futures=True)
        if broken:
            for i in list(pending):  # every unfinished job counts the lost attempt
                attempts[i] += 1
                if attempts[i] > retries:
                    del pending[i]
                    yield i, {"error": f"worker died {attempts[i]} times running this job"}


def _run_ray(fn, jobs, workers, retries, address) -> Iterator[tuple[int, Any]]:
    try:
        import ray
    except ImportError:
        raise InputError("--backend ray: Ray is not installed (pip install 'offroad-sim[ray]')") from None
    started = not ray.is_initialized()
    if started:
        runtime_env = {"env_vars": dict(WORKER_ENV)}
        if address:
            ray.init(address=address, runtime_env=runtime_env, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, runtime_env=runtime_env, include_dashboard=False, log_to_driver=False)
    try:
        task = ray.remote(num_cpus=1, max_retries=retries)(_ray_call)
        refs = {task.remote(fn, job): i for i, job in enumerate(jobs)}
        while refs:
            done, _ = ray.wait(list(refs), num_returns=1)
            for ref in done:
                i = refs.pop(ref)
                try:
                    result = ray.get(ref)
                except Exception as err:  # ray.exceptions.WorkerCrashedError after the retries, and the like
                    result = {"error": f"{type(err).__name__}: {err}"}
                yield i, result
    finally:
        if started:
            ray.shutdown()
