"""A Ray cluster of one node for the tests that join one (``--address``): a 2-CPU head in
a child process, optionally behind a Ray Client server (``ray://``), stopped when the
``with`` block ends. Started without ``ray start``, so that no ``ray stop`` is needed (it
would stop every Ray on the machine)."""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

#: The Ray Client server's script (argv: GCS address, port): ``ray.util.client.server`` in
#: proxy mode, what ``ray start --head`` runs on port 10001, but with each client's own
#: server on a port the OS picks: Ray draws those from one fixed range (23000-24000) that
#: every Ray Client server on the machine shares, so two of them starting together took the
#: same port and one failed ("Starting Ray client server failed"). It runs with gRPC's fork
#: support off (GRPC_ENABLE_FORK_SUPPORT=0): with it on, the client's server, forked from the
#: proxy's gRPC threads, died of SIGSEGV (status -11, empty logs) before it started, in
#: about 1 start in 5 beside another Ray on this 2-core machine, and in none of 8 with it off.
PROXY = """\
import socket, sys, threading
from ray.util.client.server import proxier, server

assert callable(getattr(proxier.ProxyManager, "_get_unused_port", None)), "Ray changed"


def os_port(self, family=socket.AF_INET):
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.bind(("", 0))
        return s.getsockname()[1]


proxier.ProxyManager._get_unused_port = os_port
_start = proxier.start_ray_client_server


def start_logged(*args, **kwargs):  # each client's server's exit status, in this log
    info = _start(*args, **kwargs)

    def wait():
        print("client's server exited with status", info.process.wait(), flush=True)

    threading.Thread(target=wait, daemon=True).start()
    return info


proxier.start_ray_client_server = start_logged
sys.argv = ["ray.util.client.server", "--address", sys.argv[1], "--host", "127.0.0.1",
            "--port", sys.argv[2], "--mode", "proxy"]
server.main()
"""

#: The head's script (argv: gcs|client, temp dir): prints the address to join, runs until
#: its stdin is closed. A Ray of its own (``address="local"``: never one found on the
#: machine) under its own temp dir, so that other Rays here do not matter.
HEAD = """\
import os, socket, subprocess, sys, time, ray
ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False,
         _temp_dir=sys.argv[2])
gcs = ray.get_runtime_context().gcs_address
server = None
for attempt in range(3 if sys.argv[1] == "client" else 0):  # a port another may take first
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    log = open(f"{sys.argv[2]}/client-server-{attempt}.log", "w")  # kept on a failure
    server = subprocess.Popen([sys.executable, "-c", sys.argv[3], gcs, str(port)],
                              stdout=log, stderr=subprocess.STDOUT,
                              env={**os.environ, "GRPC_ENABLE_FORK_SUPPORT": "0"})
    end = time.monotonic() + 120
    while time.monotonic() < end and server.poll() is None:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1).close()
            break
        except OSError:
            time.sleep(0.2)
    if server.poll() is None:
        gcs = f"ray://127.0.0.1:{port}"
        break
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
    (``address`` is then ``ray://127.0.0.1:PORT``), else by its GCS address. Its temp dir
    (sessions, logs) is removed at the end, and kept, named on stderr, where the block
    failed."""
    temp_dir = tempfile.mkdtemp(prefix="ray-")
    failed = True
    with open(os.path.join(temp_dir, "head.err"), "w") as err:
        proc = subprocess.Popen(
            [sys.executable, "-c", HEAD, "client" if client else "gcs", temp_dir, PROXY],
            env=ENV,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=err,
            text=True,
        )
    try:
        address = proc.stdout.readline().strip()
        assert address, f"the Ray head did not start (see {temp_dir}/head.err)"
        assert address.startswith("ray://") == client, (address, temp_dir)
        yield Head(proc, address)
        failed = False
    finally:
        proc.stdin.close()
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            proc.kill()
        if failed:
            print(f"ray_head: the Ray head's logs are kept in {temp_dir}", file=sys.stderr)
        else:
            shutil.rmtree(temp_dir, ignore_errors=True)
