"""A Ray cluster of one node for the tests that join one (``--address``): a 2-CPU head in
a child process, optionally behind a Ray Client server (``ray://``), stopped when the
``with`` block ends. Started without ``ray start``, so that no ``ray stop`` is needed (it
would stop every Ray on the machine)."""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

#: The head's script: prints the address to join, runs until its stdin is closed.
HEAD = """\
import socket, subprocess, sys, time, ray
ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
gcs = ray.get_runtime_context().gcs_address
server = None
if sys.argv[1] == "client":  # a Ray Client server, as ray start --head runs on port 10001
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    server = subprocess.Popen([sys.executable, "-m", "ray.util.client.server", "--address",
                               gcs, "--host", "127.0.0.1", "--port", str(port), "--mode",
                               "proxy"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    end = time.monotonic() + 120
    while time.monotonic() < end:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1).close()
            break
        except OSError:
            time.sleep(0.2)
    gcs = f"ray://127.0.0.1:{port}"
print(gcs, flush=True)
sys.stdin.read()  # until the test closes it
if server is not None:
    server.terminate()
    server.wait(30)
ray.shutdown()
"""

#: The environment of the head and of CLI subprocesses: this checkout importable.
ENV = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}


class Head:
    """The running head: ``address`` to join, ``process`` to ask whether it still runs."""

    def __init__(self, process: subprocess.Popen, address: str) -> None:
        self.process, self.address = process, address


@contextlib.contextmanager
def ray_head(*, client: bool = False) -> Iterator[Head]:
    """A 2-CPU Ray head for the block; ``client``: joined through a Ray Client server
    (``address`` is then ``ray://127.0.0.1:PORT``), else by its GCS address."""
    proc = subprocess.Popen(
        [sys.executable, "-c", HEAD, "client" if client else "gcs"],
        env=ENV,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        address = proc.stdout.readline().strip()
        assert address, "the Ray head did not start"
        assert address.startswith("ray://") == client, address
        yield Head(proc, address)
    finally:
        proc.stdin.close()
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            proc.kill()
