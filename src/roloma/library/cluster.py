"""Dask distributed, imported lazily: a local cluster of worker processes or a client of an
existing scheduler.

A scheduler must be trusted: Dask sends tasks and results between client, scheduler and
workers as pickles, and unpickling runs code, so whoever runs the scheduler (or can talk to it
on a plain ``tcp://`` address) can run code in this process and on the workers. Use
``tcp://`` only on a network you control; otherwise ``tls://`` with certificates
(:class:`SchedulerConfig`: a CA file and this client's certificate and key, as
``distributed.security.Security`` takes them).
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

from ..errors import MissingExtra
from .errors import LibraryError


def import_distributed() -> Any:
    """The ``distributed`` module, or :class:`MissingExtra` naming the ``cluster`` extra."""
    try:
        import distributed
    except ModuleNotFoundError:
        raise MissingExtra("distributed", "cluster") from None
    return distributed


#: Address schemes of a remote scheduler: plain TCP, or TLS with certificates.
SCHEDULER_SCHEMES = ("tcp", "tls")

#: Largest TCP port number.
MAX_PORT = 65535


@dataclass(frozen=True)
class SchedulerConfig:
    """An existing Dask scheduler to use: its address and, for ``tls://``, the certificates.

    Attributes:
        address: ``tcp://host:port`` or ``tls://host:port`` (normalized).
        ca_file: The certificate authority that signed the scheduler's certificate (PEM).
        cert_file, key_file: This client's certificate and private key (PEM).
    """

    address: str
    ca_file: Path | None = None
    cert_file: Path | None = None
    key_file: Path | None = None

    @classmethod
    def parse(cls, address: str, ca_file: str | Path | None = None, cert_file: str | Path | None = None,
              key_file: str | Path | None = None) -> SchedulerConfig:
        """Validate an address (``host:port`` means ``tcp://host:port``) and its TLS files;
        raises :class:`LibraryError` with what is wrong."""
        text = str(address).strip()
        if "://" not in text:
            text = "tcp://" + text
        scheme = text.split("://", 1)[0].lower()
        if scheme not in SCHEDULER_SCHEMES:
            raise LibraryError(f"--scheduler {address!r}: unsupported scheme {scheme!r}; give tcp://host:port "
                               f"(a trusted network) or tls://host:port with --tls-ca-file, --tls-cert, --tls-key")
        parts = urlsplit(text)
        try:
            port = parts.port
        except ValueError:
            port = None
        if not parts.hostname or port is None or not 0 < port <= MAX_PORT or parts.path not in ("", "/") \
                or parts.query or parts.fragment or parts.username:
            raise LibraryError(f"--scheduler {address!r} is not an address of the form {scheme}://host:port "
                               f"(port 1 to {MAX_PORT})")
        files = {"--tls-ca-file": ca_file, "--tls-cert": cert_file, "--tls-key": key_file}
        if scheme == "tcp" and any(v is not None for v in files.values()):
            raise LibraryError(f"TLS options ({', '.join(k for k, v in files.items() if v is not None)}) need a "
                               f"tls:// scheduler address, got {address!r}")
        if scheme == "tls":
            for flag, value in files.items():
                if value is None:
                    raise LibraryError(f"a tls:// scheduler needs {', '.join(files)}; {flag} is missing")
                if not Path(value).is_file():
                    raise LibraryError(f"{flag} {value}: no such file")
        host = f"[{parts.hostname}]" if ":" in parts.hostname else parts.hostname
        return cls(f"{scheme}://{host}:{port}", *(Path(v) if v is not None else None for v in files.values()))

    def security(self) -> Any:
        """The ``distributed.security.Security`` of a ``tls://`` address (None for ``tcp://``)."""
        if self.ca_file is None:
            return None
        from distributed.security import Security

        return Security(tls_ca_file=str(self.ca_file), tls_client_cert=str(self.cert_file),
                        tls_client_key=str(self.key_file), require_encryption=True)


@contextmanager
def batch_client(workers: int = 2, scheduler: str | SchedulerConfig | None = None) -> Iterator[Any]:
    """A ``distributed.Client``: of the scheduler ``scheduler`` (``tcp://host:port``, or a
    :class:`SchedulerConfig` with TLS), or of a new :class:`distributed.LocalCluster` of
    ``workers`` processes with one thread each (closed, with its processes, on exit)."""
    if isinstance(scheduler, str):
        scheduler = SchedulerConfig.parse(scheduler)
    distributed = import_distributed()
    if scheduler is not None:
        try:
            client = distributed.Client(scheduler.address, timeout="15s", security=scheduler.security())
        except (OSError, TimeoutError, ValueError) as exc:
            raise LibraryError(f"cannot reach the Dask scheduler at {scheduler.address}: {exc}") from None
        try:
            yield client
        finally:
            client.close()
        return
    if workers < 1:
        raise LibraryError(f"a local cluster needs at least 1 worker, got {workers}")
    cluster = distributed.LocalCluster(
        n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
        silence_logs=logging.ERROR,
    )
    try:
        client = distributed.Client(cluster)
        try:
            yield client
        finally:
            client.close()
    finally:
        cluster.close()


def worker_pids(client: Any) -> dict[str, int]:
    """Worker address -> process id of every worker of ``client``'s cluster."""
    import os

    return dict(client.run(os.getpid))
