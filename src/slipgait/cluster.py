"""Where the independent work of a sweep runs: one function builds every executor.

:func:`executor_for` is the one place that turns the command-line choice into a
``concurrent.futures.Executor`` (or ``None``, serial in this process).  Every sweep takes its
executor through that seam (``gait sweep``/``gait optimize``: the Jacobian columns and the
multipliers' maps; ``slip map``: rows of cells; ``design sweep``: chunks of design points).

=====================  ==================================================================
choice                 executor
=====================  ==================================================================
``workers == 1``       ``None``: the caller runs the tasks in this process
``workers = N``        ``local="pool"`` (the default of every command):
                       :func:`slipgait.runtime.process_pool`, N processes that die with this
                       one, talking to it over pipes: no port is opened; ``local="cluster"``
                       (Python only, an explicit opt-in): an embedded dask.distributed
                       ``LocalCluster`` of N single-threaded worker processes, on 127.0.0.1 and
                       TLS with a certificate generated for the run (:func:`local_cluster`)
``scheduler=ADDRESS``  a dask.distributed ``Client`` connected to a running scheduler
                       (``tcp://``, ``tls://``, ``ws://`` or ``wss://HOST:PORT``); its
                       ``get_executor()``
=====================  ==================================================================

Security
--------
dask ships tasks and their results as pickles (cloudpickle), and a worker runs whatever it is
sent; so does the client with what comes back.  A dask port that takes plain TCP therefore
runs the code of anyone who can connect to it, as the user who started it: on a shared
machine every local user can reach 127.0.0.1.  So no command opens a port by default (the
local workers are a process pool), and the embedded ``LocalCluster`` of ``local="cluster"``
speaks TLS only, with mutual authentication by a self-signed certificate made in memory for
the run (``distributed.security.Security.temporary()``, which needs the ``cryptography``
package; without it ``local="cluster"`` is refused), and has no dashboard.

``--scheduler`` is for a cluster that you trust, on a network that you trust.  Its address is
checked before anything connects (:func:`check_scheduler_address`): the scheme must be
``tcp``, ``tls``, ``ws`` or ``wss`` (``inproc`` reaches only a scheduler inside this process,
``ucx`` needs ucx-py: both are refused, as is anything else), the port, if given, an integer
in 1..65535.  ``tcp://`` and ``ws://`` to a host other than this machine's loopback
(127.0.0.0/8, ``::1``, ``localhost``) print a one-line warning: the tasks travel as pickles in
the clear.  ``tls://`` and ``wss://`` need certificates: mutual authentication with the files
given (``tls`` here, the ``--tls-*`` options of the commands, or dask's configuration
``distributed.comm.tls.*`` / ``DASK_DISTRIBUTED__COMM__TLS__CA_FILE`` ...); without any, the
address is refused.  The files become a ``distributed.security.Security(require_encryption=True,
...)``; start the scheduler and the workers with the same ``--tls-ca-file CA --tls-cert CERT
--tls-key KEY``.

The dask modules are imported only when a dask executor is asked for.
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
from collections.abc import Iterator
from concurrent.futures import Executor
from dataclasses import dataclass

from slipgait.errors import ConfigError

__all__ = [
    "TlsFiles",
    "executor_for",
    "local_cluster",
    "check_scheduler_address",
    "SCHEDULER_SCHEMES",
    "add_cluster_arguments",
    "check_cluster_args",
    "check_workers",
    "max_workers",
    "executor_from_args",
]

CONNECT_TIMEOUT_S = 15.0
"""How long a ``--scheduler`` client waits for the scheduler before giving up (exit 2)."""


@dataclass(frozen=True)
class TlsFiles:
    """PEM files for a TLS connection to a dask scheduler (mutual authentication).

    Attributes
    ----------
    ca_file : str
        Certificate authority that signed the scheduler's and workers' certificates.
    cert, key : str
        This client's certificate and private key.
    """

    ca_file: str
    cert: str
    key: str

    def security(self):
        """``distributed.security.Security`` requiring encryption with these files."""
        from distributed.security import Security

        for field, path in (
            ("--tls-ca-file", self.ca_file),
            ("--tls-cert", self.cert),
            ("--tls-key", self.key),
        ):
            if not os.path.isfile(path):
                raise ConfigError(field, f"file not found: {path}")
        return Security(
            tls_ca_file=self.ca_file,
            tls_client_cert=self.cert,
            tls_client_key=self.key,
            require_encryption=True,
        )


WORKERS_PER_CORE = 4
"""``--workers`` is at most this many per core (:func:`max_workers`)."""


def max_workers() -> int:
    """The most workers an executor takes: :data:`WORKERS_PER_CORE` x ``os.cpu_count()``.
    The local work is CPU-bound (compiled hop evaluations), so workers beyond the cores only
    queue, while each costs memory (a process about 150 MB): ``--workers 1000000`` took
    6.7 GB in 6 s."""
    return WORKERS_PER_CORE * max(os.cpu_count() or 1, 1)


def check_workers(workers: int | None) -> None:
    """``--workers``: at least 1, at most :func:`max_workers` (ConfigError naming it)."""
    if workers is None:
        return
    if isinstance(workers, bool) or workers < 1:
        raise ConfigError("--workers", f"must be at least 1, got {workers}")
    top = max_workers()
    if workers > top:
        raise ConfigError(
            "--workers",
            f"must be at most {top} ({WORKERS_PER_CORE} per core, {os.cpu_count() or 1} "
            f"cores here: the work is CPU-bound), got {workers}",
        )


def _check_choice(workers, scheduler, tls):
    """Every check of :func:`executor_for` that needs no connection; for a scheduler,
    ``(address, scheme, host, security)``, else None."""
    check_workers(workers)
    if scheduler is None:
        if tls is not None:
            raise ConfigError("--tls-ca-file", "TLS files are for a --scheduler connection")
        return None
    if workers is not None:
        raise ConfigError(
            "--workers", "give --workers or --scheduler, not both (the cluster has its own)"
        )
    text, scheme, host = check_scheduler_address(scheduler)
    if tls is not None and scheme not in _ENCRYPTED:
        raise ConfigError(
            "--scheduler", f"TLS files given, but {text} is not a tls:// or wss:// address"
        )
    security = tls.security() if tls is not None else None
    if scheme in _ENCRYPTED and security is None:
        from distributed.security import Security

        if not Security().tls_ca_file:  # nor in dask's configuration
            raise ConfigError(
                "--scheduler",
                f"{text} is a TLS scheduler: give --tls-ca-file, --tls-cert and --tls-key "
                "(or dask's distributed.comm.tls.* configuration)",
            )
    return text, scheme, host, security


@contextlib.contextmanager
def executor_for(
    workers: int | None = None,
    scheduler: str | None = None,
    *,
    local: str = "pool",
    tls: TlsFiles | None = None,
) -> Iterator[Executor | None]:
    """The executor for a sweep (module docstring), closed when the block ends.

    Parameters
    ----------
    workers : int, optional
        Local worker processes; default all cores (``os.cpu_count()``); 1 yields ``None``.
    scheduler : str, optional
        Address of a running dask scheduler; excludes ``workers``.
    local : {"pool", "cluster"}
        Without ``scheduler``: a process pool (every command: no port opened) or, as an
        explicit opt-in from Python, an embedded dask ``LocalCluster`` on TLS with a per-run
        certificate (:func:`local_cluster`; refused without the ``cryptography`` package).
    tls : TlsFiles, optional
        With ``scheduler``: connect over TLS with these files.

    Raises
    ------
    ConfigError
        ``--workers`` below 1 or given with ``--scheduler``; a bad scheduler address
        (:func:`check_scheduler_address`), a ``tls://``/``wss://`` one without certificates,
        or a scheduler that cannot be reached (named ``--scheduler``); ``local="cluster"``
        without ``cryptography`` (named ``--workers``).
    """
    if local not in ("pool", "cluster"):
        raise ValueError(f"local must be 'pool' or 'cluster', got {local!r}")
    remote = _check_choice(workers, scheduler, tls)
    if remote is not None:
        with _remote(*remote) as executor:
            yield executor
        return
    n = workers if workers is not None else (os.cpu_count() or 1)
    if n == 1:
        yield None
        return
    if local == "pool":
        from slipgait.runtime import process_pool

        pool = process_pool(n)
        try:
            yield pool
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
        return
    with local_cluster(n) as executor:
        yield executor


@contextlib.contextmanager
def local_cluster(n: int) -> Iterator[Executor]:
    """An embedded LocalCluster: n processes x 1 thread on 127.0.0.1, TLS only (module
    docstring: a per-run certificate, ``Security.temporary()``), no dashboard
    (:func:`executor_for` uses it for ``local="cluster"`` and n > 1; n = 1 is for measuring
    the cluster's own overhead against the serial path).

    Its worker processes watch this process and exit when it dies (distributed's
    ``AsyncProcess`` parent-alive pipe), like :func:`slipgait.runtime.process_pool`'s.

    Raises
    ------
    ConfigError
        (``--workers``) the ``cryptography`` package, needed for the certificate, is missing:
        a cluster on plain TCP would run any local user's tasks, so none is started.
    """
    from distributed import Client, LocalCluster
    from distributed.security import Security

    try:
        security = Security.temporary()
    except ImportError:
        raise ConfigError(
            "--workers",
            "the embedded dask cluster needs the cryptography package for its TLS "
            "certificate (pip install cryptography); the default process pool needs nothing",
        ) from None
    cluster = LocalCluster(
        n_workers=n,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        scheduler_port=0,
        dashboard_address=None,  # no HTTP endpoint: the dashboard has no authentication
        worker_dashboard_address=None,
        protocol="tls",
        security=security,
        silence_logs=logging.ERROR,
    )
    try:
        client = Client(cluster, set_as_default=False, security=security)
        try:
            yield client.get_executor(pure=False)
        finally:
            client.close()
    finally:
        cluster.close()


SCHEDULER_SCHEMES = ("tcp", "tls", "ws", "wss")
"""The schemes ``--scheduler`` takes (module docstring); ``tls`` and ``wss`` are encrypted."""

_ENCRYPTED = ("tls", "wss")


def _is_loopback(host: str) -> bool:
    """127.0.0.0/8, ::1 or localhost."""
    import ipaddress

    if host.lower().rstrip(".") == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def check_scheduler_address(address: str) -> tuple[str, str, str]:
    """``(address, scheme, host)`` of a ``--scheduler`` value, checked before any connection
    (module docstring): ``HOST:PORT`` alone is ``tcp://HOST:PORT``.

    Raises
    ------
    ConfigError
        (``--scheduler``) empty; a scheme other than tcp, tls, ws, wss; no host; a port that
        is not an integer in 1..65535.
    """
    text = address.strip()
    if not text:
        raise ConfigError("--scheduler", "empty address")
    if "://" not in text:
        text = f"tcp://{text}"
    scheme, rest = text.split("://", 1)
    if scheme.lower() not in SCHEDULER_SCHEMES:
        raise ConfigError(
            "--scheduler",
            f"unknown scheme {scheme!r} in {text} (expected "
            + ", ".join(f"{s}://HOST:PORT" for s in SCHEDULER_SCHEMES)
            + ")",
        )
    scheme = scheme.lower()
    text = f"{scheme}://{rest}"
    port = None
    if rest.startswith("["):  # [IPv6]:PORT
        host, _, tail = rest[1:].partition("]")
        if tail:
            if not tail.startswith(":"):
                raise ConfigError("--scheduler", f"expected {scheme}://[HOST]:PORT, got {text}")
            port = tail[1:]
    elif rest.count(":") == 1:
        host, port = rest.split(":")
    else:  # no port (dask's default, 8786), or a bare IPv6 address
        host = rest
    if not host:
        raise ConfigError("--scheduler", f"no host in {text} (expected {scheme}://HOST:PORT)")
    if port is not None and not (port.isdigit() and 1 <= int(port) <= 65535):
        raise ConfigError(
            "--scheduler", f"the port must be an integer in 1..65535, got {port!r} in {text}"
        )
    return text, scheme, host


@contextlib.contextmanager
def _remote(text: str, scheme: str, host: str, security) -> Iterator[Executor]:
    """A client of the running scheduler at ``text`` (checked by :func:`_check_choice`)."""
    from distributed import Client

    if scheme not in _ENCRYPTED and not _is_loopback(host):
        print(
            f"slipgait: warning: {text} is unencrypted: tasks and results travel as pickles "
            "in the clear, and whoever can reach it can run code on its workers; use it only "
            "on a trusted network, or tls:// with --tls-ca-file/--tls-cert/--tls-key",
            file=sys.stderr,
        )
    try:
        client = Client(text, timeout=CONNECT_TIMEOUT_S, set_as_default=False, security=security)
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ConfigError("--scheduler", f"cannot connect to {text}: {reason}") from None
    try:
        yield client.get_executor(pure=False)
    finally:
        client.close()


# --------------------------------------------------------------------- command-line options
def add_cluster_arguments(parser, workers_help: str) -> None:
    """Add ``--workers``, ``--scheduler`` and the ``--tls-*`` files to an argparse parser."""
    parser.add_argument("--workers", type=int, default=None, metavar="N", help=workers_help)
    parser.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run the tasks on a running dask.distributed cluster (tcp://, tls://, ws:// or "
        "wss://HOST:PORT) instead of local processes; tasks are pickled, so only a trusted "
        "cluster (see --tls-ca-file; tcp:// and ws:// off this machine print a warning)",
    )
    parser.add_argument(
        "--tls-ca-file", metavar="PEM", help="with a tls:// --scheduler: the CA certificate"
    )
    parser.add_argument("--tls-cert", metavar="PEM", help="with --tls-ca-file: this client's")
    parser.add_argument("--tls-key", metavar="PEM", help="with --tls-ca-file: its private key")


def _tls_from_args(args) -> TlsFiles | None:
    files = (args.tls_ca_file, args.tls_cert, args.tls_key)
    if not any(f is not None for f in files):
        return None
    if not all(f is not None for f in files):
        raise ConfigError("--tls-ca-file", "give --tls-ca-file, --tls-cert and --tls-key")
    return TlsFiles(*files)


def check_cluster_args(args) -> None:
    """The checks of :func:`executor_from_args` that need no connection (the options, the
    address, the TLS files), for a command to make before it writes anything; a command
    with ``--workers`` but no ``--scheduler`` gets the check of ``--workers`` alone."""
    if not hasattr(args, "scheduler"):
        check_workers(getattr(args, "workers", None))
        return
    _check_choice(args.workers, args.scheduler, _tls_from_args(args))


def executor_from_args(args, local: str = "pool"):
    """:func:`executor_for` from the options of :func:`add_cluster_arguments`."""
    return executor_for(args.workers, args.scheduler, local=local, tls=_tls_from_args(args))
