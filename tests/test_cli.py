"""`kinserve --help` describes every flag, and the flags reach the server's settings."""

from __future__ import annotations

import subprocess
import sys

from app.cli import parser


def test_help_describes_every_flag_with_its_variable_and_default() -> None:
    cli = parser()
    flags = [a for a in cli._actions if a.option_strings and a.dest != "help"]
    assert {a.dest for a in flags} == {"host", "port", "workers", "data_dir", "log_level"}
    for action in flags:
        assert action.help and len(action.help) > 20, action.dest
        assert f"KINSERVE_{action.dest.upper()}" in action.help and "%(default)s" in action.help, action.dest
    text = subprocess.run([sys.executable, "-m", "app.cli", "--help"], capture_output=True, text=True, check=True).stdout
    for words in ("--data-dir DIR", "KINSERVE_DATA_DIR", "/docs", "examples:", "(default: 8000; KINSERVE_PORT sets it)"):
        assert words in text, words


def test_log_level_is_case_insensitive_and_checked() -> None:
    assert parser().parse_args(["--log-level", "WARNING"]).log_level == "warning"
    done = subprocess.run([sys.executable, "-m", "app.cli", "--log-level", "loud"], capture_output=True, text=True)
    assert done.returncode == 2 and "invalid choice: 'loud'" in done.stderr


def test_the_server_bounds_each_streams_read_buffers(monkeypatch: object, tmp_path: object) -> None:
    """uvicorn queues 32 WebSocket messages per stream by default (32 × the message limit): the service queues one,
    of at most KINSERVE_MAX_STREAM_MESSAGE_BYTES + 64 KiB."""
    import pytest

    import app.cli as cli
    from app.config import get_settings
    from app.server import MESSAGE_SLACK

    mp: pytest.MonkeyPatch = monkeypatch  # type: ignore[assignment]
    seen: dict[str, object] = {}
    mp.setattr(cli.uvicorn, "run", lambda *a, **kw: seen.update(kw))
    mp.setattr(cli, "start_forkserver", lambda: None)
    mp.setattr(cli, "raise_nofile_limit", lambda: None)
    mp.setenv("KINSERVE_DATA_DIR", str(tmp_path))
    get_settings.cache_clear()
    try:
        cli.main(["--data-dir", str(tmp_path)])
    finally:
        get_settings.cache_clear()
    assert seen["ws_max_queue"] == 1
    assert seen["ws_max_size"] == (1 << 20) + MESSAGE_SLACK and seen["ws_per_message_deflate"] is False


def test_several_workers_count_in_a_fresh_folder_one_worker_in_memory(monkeypatch: object, tmp_path: object) -> None:
    """The folder /metrics adds the workers' counts up from (app/multiprocess.py): a new temporary one for more
    than one worker, removed afterwards; PROMETHEUS_MULTIPROC_DIR's if set, emptied of metric files only."""
    import os
    from pathlib import Path

    import pytest

    from app.multiprocess import ENV, metrics_dir

    mp: pytest.MonkeyPatch = monkeypatch  # type: ignore[assignment]
    mp.delenv(ENV, raising=False)
    with metrics_dir(1) as folder:
        assert folder is None and ENV not in os.environ
    with metrics_dir(2) as folder:
        assert folder is not None and folder.is_dir() and os.environ[ENV] == str(folder)
    assert not folder.exists() and ENV not in os.environ
    given = Path(str(tmp_path)) / "metrics"
    given.mkdir()
    for name in ("counter_7.db", "gauge_livesum_7.db", "histogram_7.db", "worker-7", "notes.txt"):
        (given / name).write_text("x")
    mp.setenv(ENV, str(given))
    with metrics_dir(2) as folder:
        assert folder == given and sorted(p.name for p in given.iterdir()) == ["notes.txt"]
    assert given.is_dir()
