"""Running independent jobs in-process, in local processes or on a Dask cluster, with one progress callback.

Shared by ``regress`` (one job per scene) and ``fit`` (one job per target).
A job is plain data (a dict) and its function a module-level function, so
that it can be pickled to a spawned local process or a Dask worker alike;
the function must set up its own Mitsuba variant there (a fresh process
knows none). Results come back in the jobs' order, whatever order they
finish in.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing

from mitsuba_shade.errors import InputError, OptionError

#: Seconds to wait for a scheduler before calling it unreachable.
CONNECT_TIMEOUT = 5


def connect(address: str, timeout: float = CONNECT_TIMEOUT):
    """A ``dask.distributed`` Client for ``address``, or :class:`InputError` if none answers within ``timeout`` s."""
    try:
        from distributed import Client  # optional: the `cluster` extra
    except ImportError:
        raise OptionError("scheduler", "needs dask.distributed: pip install 'mitsuba-shade[cluster]'") from None
    try:
        return Client(address, timeout=timeout)
    except (OSError, TimeoutError, ValueError) as exc:
        raise InputError(f"cannot reach the Dask scheduler at '{address}' within {timeout:g} s "
                         f"({type(exc).__name__}); start one with 'dask scheduler' or check the address") from None


def run_jobs(function, jobs: list, workers: int | None = None, scheduler: str | None = None, progress=None,
             client=None, on_result=None) -> list:
    """``[function(job) for job in jobs]``: in-process, in ``workers`` local processes, or on a Dask cluster.

    ``scheduler``: the address of a running Dask scheduler (connected with
    :func:`connect`, or pass a ``client`` already connected); ``workers``:
    that many spawned local processes (spawned, not forked: a forked
    Dr.Jit/LLVM state is not safe to reuse); neither: in this process.
    ``progress(done, total)`` is called as each job finishes, and
    ``on_result(index, result)`` with its result (so a caller can keep it
    before the others end). An exception in a job is raised here. On Ctrl-C
    (or any error) the local pool's jobs not started are cancelled and its
    processes ended, rather than waited for.
    """
    results = [None] * len(jobs)

    def done(k, i, result):
        results[i] = result
        if on_result is not None:
            on_result(i, result)
        if progress is not None:
            progress(k + 1, len(jobs))

    if scheduler is not None or client is not None:
        own = client is None
        client = client or connect(scheduler)
        try:
            futures = client.map(function, jobs, pure=False)
            index = {f.key: i for i, f in enumerate(futures)}
            from distributed import as_completed  # optional: the `cluster` extra

            for k, future in enumerate(as_completed(futures)):
                done(k, index[future.key], future.result())
        finally:
            if own:
                client.close()
    elif workers is not None and workers > 1 and len(jobs) > 1:
        pool = cf.ProcessPoolExecutor(min(workers, len(jobs)), mp_context=multiprocessing.get_context("spawn"))
        try:
            futures = {pool.submit(function, job): i for i, job in enumerate(jobs)}
            for k, future in enumerate(cf.as_completed(futures)):
                done(k, futures[future], future.result())
        except BaseException:
            # The executor's own exit would wait for every queued job. End its processes instead
            # (concurrent.futures has no public call for that: _processes is CPython's record of them).
            processes = list((getattr(pool, "_processes", None) or {}).values())
            pool.shutdown(wait=False, cancel_futures=True)
            for process in processes:
                process.terminate()
            raise
        pool.shutdown(wait=True)
    else:
        for i, job in enumerate(jobs):
            done(i, i, function(job))
    return results
