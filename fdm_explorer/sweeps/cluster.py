"""The Ray a sweep runs on: ``--address`` parsed before anything else, reached with a
stated timeout before anything is written, and the CPUs its trials ask for checked
against what the cluster has before any trial is submitted.

- :func:`address_text` (``--address``'s argparse type): ``auto``, ``HOST:PORT`` or
  ``ray://HOST[:PORT]`` (Ray Client, port 10001 by default), else one line, exit 2.
- :func:`reach`: a TCP connection to that address within :data:`CONNECT_TIMEOUT_S`
  (``auto``: the address of the newest cluster started on this machine); a refused or
  silent address is one line, exit 2, and Ray is not started.
- :func:`check_cpus`: a trial asking for more CPUs than the local Ray or the cluster has
  would wait forever: refused (one line, exit 2), except on a cluster that may grow (one
  started by Ray's cluster launcher, with an autoscaler: :func:`may_grow`, Ray Tune's own
  test), where one line says which trials wait and what they ask for.
"""

from __future__ import annotations

import os
import re
import socket
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

#: The longest wait [s] for the ``--address`` to answer (a TCP connection).
CONNECT_TIMEOUT_S = 10.0
#: Ray Client's port when ``ray://HOST`` names none (``ray start --head``'s).
CLIENT_PORT = 10001
#: What Ray's cluster launcher leaves on the head node of an autoscaling cluster.
BOOTSTRAP_CONFIG = "~/ray_bootstrap_config.yaml"

_HOST = r"(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+)"
_ADDRESS = re.compile(rf"(?P<client>ray://)?(?P<host>{_HOST})(:(?P<port>[0-9]{{1,5}}))?")


def address_text(text: str) -> str:
    """``--address``'s type: ``auto``, ``HOST:PORT`` or ``ray://HOST[:PORT]``; an
    ``argparse.ArgumentTypeError`` (one line, exit 2) else."""
    import argparse

    if text == "auto":
        return text
    m = _ADDRESS.fullmatch(text)
    port = m and m["port"]
    if m is None or (port is None and not m["client"]) or (port and not 1 <= int(port) <= 65535):
        raise argparse.ArgumentTypeError(
            f"{text!r} is no Ray address: give auto, HOST:PORT (a cluster's GCS, e.g. "
            "10.0.0.1:6379) or ray://HOST:PORT (its Ray Client server)"
        )
    return text


def host_port(address: str) -> tuple[str, int]:
    """The host and port a parsed ``HOST:PORT`` or ``ray://HOST[:PORT]`` names."""
    m = _ADDRESS.fullmatch(address)
    assert m is not None, address
    port = int(m["port"]) if m["port"] else CLIENT_PORT
    return m["host"].strip("[]"), port


def reach(address: str, timeout_s: float = CONNECT_TIMEOUT_S) -> str:
    """The address to give ``ray.init`` once it answered a TCP connection within
    ``timeout_s``; a one-line ``ValueError`` if it did not (or, for ``auto``, if no
    cluster was started on this machine)."""
    target = address
    if address == "auto":
        try:
            from ray._private.services import canonicalize_bootstrap_address_or_die

            target = canonicalize_bootstrap_address_or_die("auto")
        except Exception as exc:  # ConnectionError: none found; anything Ray raises
            raise ValueError(
                f"--address auto: no running Ray cluster found on this machine "
                f"({' '.join(str(exc).split())[:200]}): start one with ray start "
                "--head, or give its HOST:PORT"
            ) from None
    host, port = host_port(target)
    try:
        socket.create_connection((host, port), timeout=timeout_s).close()
    except OSError as exc:
        why = "no answer" if isinstance(exc, TimeoutError) else (exc.strerror or str(exc))
        raise ValueError(
            f"--address {address}: cannot reach a Ray cluster at {host}:{port} "
            f"within {timeout_s:g} s ({why}); nothing was written"
        ) from None
    return target


def may_grow() -> bool:
    """Whether this cluster may add nodes: its head was set up by Ray's cluster launcher
    (which leaves :data:`BOOTSTRAP_CONFIG`), as Ray Tune decides it."""
    return Path(BOOTSTRAP_CONFIG).expanduser().exists()


def local_cpus(cpus: int | None) -> int:
    """The CPUs of the local Ray a sweep starts (``--cpus``, default: this machine's)."""
    return cpus or os.cpu_count() or 1


def check_cpus(
    specs: Sequence[dict[str, Any]],
    total: int,
    where: str,
    say: Callable[[str], None] | None = None,
    grows: bool = False,
) -> None:
    """Refuse (one-line ``ValueError``) a task asking for more CPUs than ``total`` (the
    Ray's: ``where`` says whose); on a cluster that ``grows``, say once (``say``) which
    tasks wait for it and what they ask for instead."""
    big = [s for s in specs if s["cpus"] > total]
    if not big:
        return
    most = max(big, key=lambda s: s["cpus"])
    names = ", ".join(s["id"] for s in big[:3]) + (
        f" and {len(big) - 3} more" if len(big) > 3 else ""
    )
    if grows and say is not None:
        say(
            f"{len(big)} task(s) ({names}) ask for up to {most['cpus']} CPUs each, more than "
            f"{where}'s {total} now: they wait until the cluster grows (its autoscaler)"
        )
        return
    raise ValueError(
        f"{len(big)} task(s) ({names}) ask for {most['cpus']} CPUs each "
        f"([resources] cpus, or a linked axis value's cpus), more than {where}'s "
        f"{total}: they would wait forever; ask for at most {total}"
    )
