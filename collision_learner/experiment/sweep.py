"""Independent runs, in this process, on a local process pool, or on a Ray cluster, behind one progress bar.

A run is ``function(job, progress)``. It reports how far it has got with ``progress.done(count)``, a running total,
so that a run retried after its worker died counts its progress once, never twice. ``sweep`` yields
``(index, result)`` as runs finish: one result per run, whichever attempt produced it. With Ray, every host needs
this project set up as this one is (its venv runs the workers), and failed runs are retried (``RAY_RETRIES``).
"""

import argparse
import multiprocessing
import queue
import signal
import socket
import time
from typing import Callable, Iterator, Optional

RAY_RETRIES = 3               # attempts after the first, when a run's worker or host dies
POLL_SECONDS = 0.2
CONNECT_SECONDS = 5.0      # for the head's port to answer
CLUSTER_EXTRA = ".venv/bin/pip install -e '.[cluster]'"


class SweepError(RuntimeError):
    """A sweep that cannot run (no Ray, no cluster at the address) or a run that failed every attempt."""


def _host_and_port(address: str) -> tuple[str, str]:
    host, _, port = address.removeprefix("ray://").rpartition(":")
    return host, port


def cluster_address(text: str) -> str:
    """--cluster's value: 'auto', HOST:PORT or ray://HOST:PORT."""
    host, port = _host_and_port(text)
    if text != "auto" and not (host and port.isdigit() and 0 < int(port) < 65536):
        raise argparse.ArgumentTypeError(f"expected 'auto', HOST:PORT or ray://HOST:PORT, got {text!r}")
    return text


def add_cluster_option(parser) -> None:
    parser.add_argument("--cluster", metavar="ADDRESS", type=cluster_address, default=None, help=(
        "run on a Ray cluster instead of local processes: 'auto' (the cluster this host is part of), the head's "
        f"HOST:PORT, or ray://HOST:PORT (Ray Client); needs Ray ({CLUSTER_EXTRA}) and every host set up as this "
        "one; the same seeds give the same results"))


class Progress:
    """A run's channel to the bar: ``done(count)`` says how much of this run is done so far."""

    def __init__(self, channel, key: int):
        self._channel, self._key = channel, key

    def done(self, count: int) -> None:
        self._channel.put((self._key, count))


class _Tally:
    """The bar's count: for each run, the most it has reported, so that a retried run's repeats add nothing."""

    def __init__(self, bar):
        self.bar, self._best = bar, {}

    def report(self, key: int, count: int) -> None:
        gain = count - self._best.get(key, 0)
        if gain > 0:
            self._best[key] = count
            if self.bar is not None:
                self.bar.update(gain)

    def drain(self, channel) -> None:
        while True:
            try:
                self.report(*channel.get_nowait())
            except queue.Empty:
                return


def _run(function: Callable, job, channel, key: int):
    return function(job, None if channel is None else Progress(channel, key))


def sweep(function: Callable, jobs: list, processes: int, cluster: Optional[str] = None, bar=None,
          tracked: bool = False) -> Iterator[tuple]:
    """``function(job, progress)`` for every job; yields ``(index, result)`` as each finishes. ``processes``: local
    processes (1: this one); ``cluster``: a Ray address instead. The bar counts what runs report through
    ``progress`` when ``tracked``, else finished runs (``progress`` is then None)."""
    if not jobs:            # a resumed bench with nothing left: no pool of no workers, no cluster to reach
        return
    tally = _Tally(bar)
    if cluster is not None:
        runs = _on_ray(function, jobs, cluster, tally, tracked)
    elif processes == 1:
        runs = _here(function, jobs, tally, tracked)
    else:
        runs = _on_pool(function, jobs, processes, tally, tracked)
    for index, result in runs:
        if not tracked:
            tally.report(index, 1)
        yield index, result


def _here(function, jobs, tally, tracked) -> Iterator[tuple]:
    channel = queue.SimpleQueue() if tracked else None
    for index, job in enumerate(jobs):
        result = _run(function, job, channel, index)
        if tracked:
            tally.drain(channel)
        yield index, result


_worker_channel = None       # a pool worker's queue to the bar, given at its start (a Queue cannot be an argument)


def _join_channel(channel) -> None:
    global _worker_channel
    _worker_channel = channel


def _run_in_worker(function: Callable, job, key: int):
    return _run(function, job, _worker_channel, key)


def _on_pool(function, jobs, processes, tally, tracked) -> Iterator[tuple]:
    context = multiprocessing.get_context("spawn")
    channel = context.Queue() if tracked else None
    # The workers start with SIGINT ignored, which they keep across exec (a blocked one they would not), so a
    # terminal's Ctrl-C, which reaches the whole process group, never breaks their start-up into tracebacks and
    # broken pipes; this process ends them when it is interrupted. It ignores SIGINT only while it spawns them
    # (milliseconds), not while they import: a Ctrl-C a second in is seen (a manager process, whose start waited
    # for its import, missed 2 in 9).
    interrupt = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        pool = context.Pool(min(processes, len(jobs)), initializer=_join_channel, initargs=(channel,))
    finally:
        signal.signal(signal.SIGINT, interrupt)
    with pool:
        pending = {pool.apply_async(_run_in_worker, (function, job, index)): index for index, job in enumerate(jobs)}
        while pending:
            if tracked:
                tally.drain(channel)
            finished = [result for result in pending if result.ready()]
            if not finished:
                time.sleep(POLL_SECONDS)
            for result in finished:
                yield pending.pop(result), result.get()
        if tracked:
            tally.drain(channel)


def _check_reachable(cluster: str) -> None:
    """A head that does not answer is refused within seconds: Ray itself retries for minutes."""
    address = cluster
    if cluster == "auto":       # what `ray start` last joined on this host (Ray's own lookup)
        from ray._private.services import canonicalize_bootstrap_address_or_die
        try:
            address = canonicalize_bootstrap_address_or_die("auto")
        except ConnectionError:
            raise SweepError("--cluster auto found no Ray cluster that this host is part of (start one with "
                             "`ray start`, or give the head's HOST:PORT)") from None
    host, port = _host_and_port(address)
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=CONNECT_SECONDS).close()
    except OSError as error:
        raise SweepError(f"no Ray cluster answers at {address!r}: {error.strerror or error}") from None


def _connect(cluster: str):
    try:
        import ray
    except ImportError:
        raise SweepError(f"--cluster needs Ray, an optional extra: {CLUSTER_EXTRA}") from None
    _check_reachable(cluster)
    try:
        ray.init(address=cluster, logging_level="ERROR", log_to_driver=False)
    except (ConnectionError, ValueError, RuntimeError) as error:
        raise SweepError(f"cannot reach a Ray cluster at {cluster!r}: {str(error).splitlines()[0]}") from None
    return ray


def _progress_queue(ray):
    """A queue on this host's node, so that losing another host loses no progress report."""
    from ray.util.queue import Queue
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy
    here = NodeAffinitySchedulingStrategy(ray.get_runtime_context().get_node_id(), soft=False)
    return Queue(actor_options={"num_cpus": 0, "scheduling_strategy": here})


def _on_ray(function, jobs, cluster, tally, tracked) -> Iterator[tuple]:
    ray = _connect(cluster)
    try:
        channel = _progress_queue(ray) if tracked else None
        remote = ray.remote(num_cpus=1, max_retries=RAY_RETRIES, retry_exceptions=False)(_run)
        pending = {remote.remote(function, job, channel, index): index for index, job in enumerate(jobs)}
        try:
            while pending:
                finished, _ = ray.wait(list(pending), num_returns=len(pending), timeout=POLL_SECONDS)
                if tracked:
                    for key, count in channel.get_nowait_batch(channel.qsize()):
                        tally.report(key, count)
                for reference in finished:
                    index = pending.pop(reference)
                    try:
                        result = ray.get(reference)
                    except ray.exceptions.RayTaskError as error:      # the run's own exception, as locally
                        raise error.cause from None
                    except ray.exceptions.RayError as error:
                        raise SweepError(f"run {index + 1} failed on the cluster after {RAY_RETRIES + 1} "
                                         f"attempts: {str(error).splitlines()[0]}") from None
                    yield index, result
        finally:
            for reference in pending:
                ray.cancel(reference, force=True)
    finally:
        ray.shutdown()
