"""A data set's runs on Dask distributed: ``--scheduler tcp://HOST:PORT`` or ``local:N``.

One task per run (:func:`~mc_sim_bringup.dataset.campaign.run_job`), in the order given
(:func:`~mc_sim_bringup.dataset.running.generate` submits the longest runs first). The
workers write the bags and the completion markers into the output directory, which must
be one shared directory under the same absolute path on the client and on every worker;
the client writes the labels. A worker that dies is replaced and its run redone by Dask
(``distributed.scheduler.allowed-failures`` times, then :class:`WorkerLostError`).

``dask`` and ``distributed`` are imported only here, when a scheduler is asked for.
"""

from __future__ import annotations

import logging
import re
import uuid
from contextlib import ExitStack
from typing import Callable, Iterator, Sequence

from mc_sim_core.errors import ConfigError
from mc_sim_bringup.dataset.campaign import Job, WorkerLostError
from mc_sim_bringup.dataset.labels import RunRecord

_ADDRESS = re.compile(r"(tcp|tls)://(\[[0-9A-Fa-f:.]+\]|[^\s:/\[\]]+):(\d{1,5})")
_LOCAL = re.compile(r"local:(\d+)")


def parse_scheduler(spec: str) -> tuple[str, str | int]:
    """``("local", N)`` for ``local:N`` (N >= 1 worker processes on loopback), or
    ``("address", spec)`` for ``tcp://HOST:PORT`` / ``tls://HOST:PORT``; ConfigError else."""
    m = _LOCAL.fullmatch(spec)
    if m:
        n = int(m.group(1))
        if n < 1:
            raise ConfigError("--scheduler", "", f"{spec!r}: local:N needs N >= 1 worker processes")
        return "local", n
    if _ADDRESS.fullmatch(spec):
        return "address", spec
    raise ConfigError("--scheduler", "", f"{spec!r}: expected tcp://HOST:PORT (a running Dask scheduler) or "
                      "local:N (a LocalCluster of N worker processes on this machine)")


def _check_listening(address: str, timeout_s: float) -> None:
    """Fail at once (ConfigError) when nothing listens at ``address``: Dask's client
    would retry until its timeout."""
    import socket

    m = _ADDRESS.fullmatch(address)
    assert m is not None
    host = m.group(2).strip("[]")
    try:
        socket.create_connection((host, int(m.group(3))), timeout=timeout_s).close()
    except OSError as exc:
        raise ConfigError("--scheduler", "", f"{address}: no Dask scheduler answered ({exc})") from None


def dask_map(fn: Callable[[Job], RunRecord], jobs: Sequence[Job], scheduler: str,
             connect_timeout_s: float = 10.0) -> Iterator[RunRecord]:
    """Run ``fn(job)`` as one Dask task per job on ``scheduler``; yield the records in
    completion order. A ``local:N`` cluster lives as long as the iteration."""
    kind, arg = parse_scheduler(scheduler)
    try:
        import distributed
        from distributed.scheduler import KilledWorker
    except ImportError as exc:
        raise ConfigError("--scheduler", "", f"{scheduler}: needs the Python packages dask and distributed "
                          f"(pinned in requirements.txt): {exc}") from None
    with ExitStack() as stack:
        if kind == "local":
            cluster = stack.enter_context(distributed.LocalCluster(
                n_workers=int(arg), threads_per_worker=1, processes=True, host="127.0.0.1",
                dashboard_address=None, silence_logs=logging.ERROR))
            address = cluster.scheduler_address
        else:
            address = str(arg)
            _check_listening(address, connect_timeout_s)
        try:
            client = stack.enter_context(distributed.Client(address, timeout=connect_timeout_s))
        except (OSError, TimeoutError) as exc:
            raise ConfigError("--scheduler", "", f"{address}: no Dask scheduler answered within "
                              f"{connect_timeout_s:g} s ({exc})") from None
        token = uuid.uuid4().hex[:8]
        futures = [client.submit(fn, job, key=f"mc-sim-run-{job.spec.index:04d}-{token}", pure=False)
                   for job in jobs]
        pending = distributed.as_completed(futures)
        del futures  # a finished task's result is freed once yielded
        for fut in pending:
            try:
                rec = fut.result()
            except KilledWorker as exc:
                raise WorkerLostError(f"Dask gave up on a run after its workers died repeatedly ({exc})") from None
            fut.release()
            yield rec
