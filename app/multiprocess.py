"""Where the worker processes of one server keep their Prometheus metrics, so that ``/metrics`` adds them up.

With ``kinserve --workers N`` (N > 1) each worker counts in memory-mapped files of
``PROMETHEUS_MULTIPROC_DIR`` (prometheus_client's multiprocess mode) and a scrape of any
worker reads every worker's files (:func:`app.metrics.exposition`). prometheus_client
decides on that mode when it is first imported, so the folder is chosen here, in the
server's parent process, before any worker starts, and emptied of an earlier run's
files. This module imports nothing of prometheus_client: the parent never counts.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

ENV = "PROMETHEUS_MULTIPROC_DIR"
# prometheus_client's files (<type>[_<gauge mode>]_<pid>.db) and this service's mark of each worker serving
FILES = ("counter_*.db", "histogram_*.db", "summary_*.db", "gauge_*.db", "worker-*")


def worker_mark(folder: Path, pid: int) -> Path:
    """The file that says process ``pid`` is a worker answering requests (:func:`app.metrics.serving`)."""
    return folder / f"worker-{pid}"


def empty(folder: Path) -> None:
    """Remove an earlier run's metric files from ``folder`` (only those: it may be a folder shared with others)."""
    for pattern in FILES:
        for path in folder.glob(pattern):
            path.unlink(missing_ok=True)


@contextmanager
def metrics_dir(workers: int) -> Iterator[Path | None]:
    """For the server's parent, around the server's run: the folder the workers share their metrics through.

    ``PROMETHEUS_MULTIPROC_DIR`` if set (created if missing, emptied of metric files), else a new temporary
    folder for more than one worker (removed afterwards); None for one worker without the variable, which
    then keeps its metrics in memory. The workers inherit the variable from this process's environment.
    """
    given = os.environ.get(ENV)
    if given:
        folder = Path(given)
        folder.mkdir(parents=True, exist_ok=True)
        empty(folder)
        yield folder
        return
    if workers <= 1:
        yield None
        return
    folder = Path(tempfile.mkdtemp(prefix="kinserve-metrics-"))
    os.environ[ENV] = str(folder)
    try:
        yield folder
    finally:
        os.environ.pop(ENV, None)
        shutil.rmtree(folder, ignore_errors=True)
