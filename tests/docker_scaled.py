"""The image scaled out: two containers of it on one SeaweedFS bucket (the compose.scale.yaml arrangement, without
the proxy). Run by tests/docker_smoke.sh: load through one, compute through the other, see the record in the
bucket, delete through one and see 404 on the other within the TTL.

    python tests/docker_scaled.py docker IMAGE          # a Docker engine: docker run --network host
    python tests/docker_scaled.py RUN-IMAGE.SH IMAGE    # podman's stand-in (../shared/DOCKER.md)
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests.seaweed import free_ports, seaweedfs  # noqa: E402

TTL = 2.0


def call(url: str, method: str = "GET", body: object | None = None) -> tuple[int, object]:
    data = None if body is None else json.dumps(body).encode()
    request = urllib.request.Request(url, data=data, method=method, headers={"content-type": "application/json"})
    try:
        with urllib.request.urlopen(request, timeout=30) as r:
            text = r.read()
            return r.status, json.loads(text) if text else None
    except urllib.error.HTTPError as e:
        return e.code, json.loads(e.read() or b"null")


def wait_up(url: str, proc: subprocess.Popen[bytes], log: Path) -> None:
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise SystemExit(f"the container exited: {log.read_text()[-2000:]}")
        try:
            if call(f"{url}/health")[0] == 200:
                return
        except OSError:
            pass
        time.sleep(0.5)
    raise SystemExit(f"no /health at {url} within 90 s: {log.read_text()[-2000:]}")


def main() -> None:
    runner, image = sys.argv[1:3]
    folder = Path(tempfile.mkdtemp(prefix="kinserve-scaled-"))
    with seaweedfs(folder / "s3") as store:
        env = {**store.env, "KINSERVE_STORE": "s3://kinserve/smoke", "KINSERVE_STORE_TTL": str(TTL)}
        procs, urls = [], []
        try:
            for port in free_ports(2):
                data = folder / f"data-{port}"
                data.mkdir()
                data.chmod(0o777)  # the image's user (uid 10001) writes here
                settings = {**env, "KINSERVE_PORT": str(port)}
                options = ["-v", f"{data}:/data", *(x for k, v in settings.items() for x in ("-e", f"{k}={v}"))]
                if runner == "docker":
                    command = ["docker", "run", "--rm", "--network", "host", *options, image]
                else:
                    command = [runner, image, *options]  # run-image.sh IMAGE [-v HOST:CTR]... [-e K=V]...
                log = folder / f"replica-{port}.log"
                procs.append((subprocess.Popen(command, stdout=log.open("wb"), stderr=subprocess.STDOUT), log))
                urls.append(f"http://127.0.0.1:{port}")
            for url, (proc, log) in zip(urls, procs, strict=True):
                wait_up(url, proc, log)
            a, b = urls
            status, robot = call(f"{a}/robots", "POST", {"dh": {"name": "scaled", "links": [{"a": 1, "alpha": 0}, {"a": 0.5, "alpha": 0}]}})
            assert status == 201, (status, robot)
            robot_id = robot["id"]  # type: ignore[index]
            status, answer = call(f"{b}/robots/{robot_id}/jacobian", "POST", {"q": [0, 0]})
            assert status == 200 and [round(r[0], 12) for r in answer["jacobian"]] == [0, 1.5, 0, 0, 0, 1], (status, answer)  # type: ignore[index]
            assert any(k.endswith(f"{robot_id}.json") for k in store.keys("smoke/")), store.keys("smoke/")
            assert call(f"{b}/robots/{robot_id}", "DELETE")[0] == 204
            time.sleep(TTL + 0.5)
            status, answer = call(f"{a}/robots/{robot_id}/jacobian", "POST", {"q": [0, 0]})
            assert status == 404, (status, answer)
            print("scaled: two containers on one bucket: load, compute, delete seen within the TTL")
        finally:
            for url, (proc, _) in zip(urls, procs, strict=False):
                stop(int(url.rsplit(":", 1)[1]), proc)


def stop(port: int, proc: subprocess.Popen[bytes]) -> None:
    """The server listening on ``port`` (the stand-in that runs the image then returns), then the stand-in."""
    listing = subprocess.run(["ss", "-ltnpH", f"sport = :{port}"], capture_output=True, text=True, check=False).stdout
    for pid in set(re.findall(r"pid=(\d+)", listing)):
        subprocess.run(["kill", pid], check=False)
    try:
        proc.wait(timeout=20)
    except subprocess.TimeoutExpired:
        proc.kill()


if __name__ == "__main__":
    main()
