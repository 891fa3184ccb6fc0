"""A real server process on a free loopback port, for tests and benchmarks."""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import httpx

from .ports import free_port


@dataclass(frozen=True)
class LiveServer:
    url: str
    pid: int
    stderr: Path  # the server's log so far (a file, not a pipe: a full pipe would block the server's logging)


def rss_kib(pid: int) -> int:
    """Resident memory of a process and its children (uvicorn workers), KiB, from /proc."""
    total = 0
    pids = [pid]
    try:
        children = Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
        pids += [int(c) for c in children]
    except OSError:
        pass
    for p in pids:
        try:
            for line in Path(f"/proc/{p}/status").read_text().splitlines():
                if line.startswith("VmRSS:"):
                    total += int(line.split()[1])
        except OSError:
            continue
    return total


@contextmanager
def live_server(
    data_dir: Path,
    workers: int = 1,
    env: dict[str, str] | None = None,
    args: Sequence[str] = (),
    module: str = "app.cli",
    port: int | None = None,
    cwd: Path | None = None,
) -> Iterator[LiveServer]:
    """Run ``kinserve`` (the console script's module) and yield its URL and PID; stop it afterwards.

    ``args`` are appended to the command line; ``module`` runs another server
    with the same ``--host/--port/--workers`` flags instead (``uvicorn``, with
    ``args=["app.main:create_app", "--factory", ...]``), for comparisons. ``cwd``: the folder the server runs
    in, whose ``app/`` it imports (another checkout's, to compare two versions; default this process's).
    """
    port = port if port is not None else free_port()
    full_env = {**os.environ, "KINSERVE_DATA_DIR": str(data_dir), "KINSERVE_LOG_LEVEL": "warning", **(env or {})}
    cmd = [sys.executable, "-m", module, "--host", "127.0.0.1", "--port", str(port), "--workers", str(workers), *args]
    fd, name = tempfile.mkstemp(prefix="kinserve-", suffix=".log")
    log = Path(name)
    with os.fdopen(fd, "wb") as err:
        proc = subprocess.Popen(cmd, env=full_env, stdout=subprocess.DEVNULL, stderr=err, cwd=cwd)
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                if httpx.get(f"{url}/health", timeout=1).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            if proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"server did not start: {log.read_text(errors='replace')[-2000:]}")
            time.sleep(0.1)
        yield LiveServer(url, proc.pid, log)
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        log.unlink(missing_ok=True)
