"""A map of independent runs: in this process, in local worker processes or on Ray.

``rowbot-compare``'s runs are independent by construction (each is a seed, a plant, a
policy), so running them in parallel is a map, and this module is that map over the
engines that exist: :class:`concurrent.futures.ProcessPoolExecutor` with the ``spawn``
start method (``workers``) or Ray tasks (``ray``: a cluster's address, or ``""`` for a
local Ray). No scheduling of its own: the executor or Ray decides where and when each
run goes; this module collects the results **in the order of the items** (so the tables
built from them are the same byte for byte as a serial run's), calls ``on_result`` as
each completes (the progress bar), and reports every failed item through ``on_failure``
before raising :class:`RunsFailed` naming all of them, so that no run is lost silently.

``function`` must be picklable by reference (a module-level function, or a
``functools.partial`` of one with picklable arguments), since a worker process imports it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

__all__ = ["RunsFailed", "map_runs"]


class RunsFailed(RuntimeError):
    """Some items of :func:`map_runs` raised: ``failures`` holds ``(item, message)``."""

    def __init__(self, failures: Sequence[tuple[Any, str]], describe: Callable[[Any], str]):
        self.failures = list(failures)
        lines = [f"{describe(item)}: {message}" for item, message in self.failures]
        super().__init__(f"{len(lines)} run(s) failed:\n  " + "\n  ".join(lines))


def _message(why: BaseException) -> str:
    cause = getattr(why, "cause", None)  # ray.exceptions.RayTaskError: the task's own error
    if isinstance(cause, BaseException):
        why = cause
    return f"{type(why).__name__}: {why}"


def _call(function: Callable[[Any], Any], item: Any) -> Any:
    return function(item)


def map_runs(function: Callable[[Any], Any], items: Sequence[Any], *, workers: int = 1,
             ray: str | None = None, on_result: Callable[[Any, Any], None] | None = None,
             on_failure: Callable[[Any, str], None] | None = None,
             describe: Callable[[Any], str] = repr) -> list[Any]:
    """``[function(item) for item in items]``, computed serially (``workers=1`` and no
    ``ray``), in ``workers`` spawned processes, or as Ray tasks (``ray``: an address, or
    ``""`` for a local Ray of ``workers`` CPUs when ``workers > 1``, else all of them).

    ``on_result(item, result)`` is called in completion order, ``on_failure(item, message)``
    for each item that raised; the others still run. Raises :class:`RunsFailed` if any item
    failed, after all have finished.
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    results: dict[int, Any] = {}
    failures: list[tuple[int, str]] = []

    def done(index: int, result: Any) -> None:
        results[index] = result
        if on_result is not None:
            on_result(items[index], result)

    def failed(index: int, why: BaseException) -> None:
        failures.append((index, _message(why)))
        if on_failure is not None:
            on_failure(items[index], failures[-1][1])

    if ray is not None:
        _map_ray(function, items, ray, workers, done, failed)
    elif workers == 1:
        for index, item in enumerate(items):
            try:
                result = function(item)
            except Exception as why:  # noqa: BLE001  (reported with its item, then raised)
                failed(index, why)
            else:
                done(index, result)
    else:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor, as_completed

        pool = ProcessPoolExecutor(max_workers=min(workers, max(len(items), 1)),
                                   mp_context=multiprocessing.get_context("spawn"))
        try:
            futures = {pool.submit(_call, function, item): i for i, item in enumerate(items)}
            for future in as_completed(futures):
                why = future.exception()
                if why is not None:
                    failed(futures[future], why)
                else:
                    done(futures[future], future.result())
        except BaseException:  # Ctrl-C, a dead worker: drop the runs not started yet
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        pool.shutdown()
    if failures:
        raise RunsFailed([(items[i], m) for i, m in sorted(failures)], describe)
    return [results[i] for i in range(len(items))]


def _map_ray(function: Callable[[Any], Any], items: Sequence[Any], address: str, workers: int,
             done: Callable[[int, Any], None], failed: Callable[[int, BaseException], None]) -> None:
    """The Ray branch of :func:`map_runs`: one task per item (1 CPU each), collected with
    ``ray.wait`` as they finish. Joins the cluster at ``address`` (``"auto"``, or
    ``ray://host:10001``), or starts a local Ray for ``address == ""`` and shuts it down
    afterwards."""
    try:
        import ray
    except ModuleNotFoundError:
        raise ValueError("--ray needs Ray: pip install 'rowbot-env[distributed]'") from None
    local = address == ""
    started = False
    if not ray.is_initialized():
        if local:
            ray.init(num_cpus=workers if workers > 1 else None, include_dashboard=False,
                     log_to_driver=False, configure_logging=False)
        else:
            ray.init(address=address, log_to_driver=False, configure_logging=False)
        started = True
    try:
        task = ray.remote(num_cpus=1)(_call)
        shared = ray.put(function)
        pending = {task.remote(shared, item): i for i, item in enumerate(items)}
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                index = pending.pop(ref)
                try:
                    result = ray.get(ref)
                except Exception as why:  # noqa: BLE001  (RayTaskError wraps the run's error)
                    failed(index, why)
                else:
                    done(index, result)
    finally:
        if started:
            ray.shutdown()
