"""Where episodes run: in this process, in K spawned worker processes, or on a Ray cluster.

Each executor takes the jobs and yields (job, summary) as episodes finish, in any order; the
caller records them. Leaving the generator early (an error, Ctrl-C) stops the workers: an
episode that had not finished is not yielded, so it is run again on the next start.
"""

from __future__ import annotations

import multiprocessing
import signal
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from vexm_bt.errors import VexmError
from vexm_bt.experiment.episode import run_episode, run_episode_packed, unpack

Job = dict[str, Any]


def run_inline(jobs: list[Job]) -> Iterator[tuple[Job, dict]]:
    for job in jobs:
        yield job, run_episode(job)


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle: it stops the pool


def run_processes(jobs: list[Job], workers: int) -> Iterator[tuple[Job, dict]]:
    """K spawned processes (never forked: pybullet and torch state must not be copied)."""
    context = multiprocessing.get_context("spawn")
    pool = context.Pool(min(workers, len(jobs)) or 1, initializer=_ignore_sigint)
    finished = False
    try:
        for index, summary in pool.imap_unordered(_indexed, list(enumerate(jobs))):
            yield jobs[index], summary
        finished = True
    finally:
        if finished:
            pool.close()
        else:
            pool.terminate()  # running episodes are dropped: they run again on the next start
        pool.join()


def _indexed(item: tuple[int, Job]) -> tuple[int, dict]:
    index, job = item
    return index, run_episode(job)


def require_ray():
    """The ray module, imported only when --ray is given; missing, a one-line error with the fix."""
    try:
        import ray
    except ImportError:
        raise VexmError("--ray needs the optional ray package, which is not installed", fix='pip install -e ".[ray]"') from None
    return ray


def run_ray(jobs: list[Job], address: str) -> Iterator[tuple[Job, dict]]:
    """One Ray task per episode; each returns its run folder's files, written here."""
    ray = require_ray()
    try:
        ray.init(address=address, ignore_reinit_error=True, log_to_driver=False, include_dashboard=False)
    except Exception as exc:  # ray raises ConnectionError, RuntimeError, ValueError... for a bad address
        raise VexmError(f"cannot reach the Ray cluster at {address!r}: {exc}".splitlines()[0],
                        fix="start one with 'ray start --head', pass its address, or 'local' for a cluster on this machine") from None
    remote = ray.remote(run_episode_packed)
    pending = {remote.remote(job): job for job in jobs}
    try:
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                job = pending.pop(ref)
                packed = ray.get(ref)
                unpack(packed["files"], Path(job["folder"]))
                yield job, packed["summary"]
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)
        ray.shutdown()


def execute(jobs: list[Job], workers: int = 1, ray_address: str | None = None) -> Iterator[tuple[Job, dict]]:
    if ray_address:
        return run_ray(jobs, ray_address)
    if workers > 1 and len(jobs) > 1:
        return run_processes(jobs, workers)
    return run_inline(jobs)
