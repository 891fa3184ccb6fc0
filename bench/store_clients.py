"""Object-store client latency: boto3 (what kinserve uses) vs obstore (if installed), against SeaweedFS on loopback.

    python bench/store_clients.py            # 300 conditional PUTs, GETs and HEADs of a 4 KB record each

One call at a time, so the figures are per-call latency (client CPU + loopback + the store). Writes
``bench/results/store-clients-<UTC>.json``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.seaweed import ACCESS_KEY, BUCKET, REGION, SECRET_KEY, seaweedfs  # noqa: E402


def timed(n: int, call: Callable[[int], object]) -> dict[str, float]:
    times = []
    for k in range(n):
        t0 = time.perf_counter()
        call(k)
        times.append(time.perf_counter() - t0)
    times.sort()
    return {"median_ms": round(1e3 * statistics.median(times), 3), "p90_ms": round(1e3 * times[int(0.9 * n)], 3)}


def main() -> None:
    cli = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    cli.add_argument("-n", type=int, default=300)
    args = cli.parse_args()
    body = b"x" * 4096
    out: dict[str, object] = {"when": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "calls": args.n, "record_bytes": len(body)}
    with tempfile.TemporaryDirectory(prefix="kinserve-clients-") as tmp, seaweedfs(Path(tmp)) as weed:
        s3 = weed.client()
        out["boto3"] = {
            "put_if_none_match": timed(args.n, lambda k: s3.put_object(Bucket=BUCKET, Key=f"b/{k}", Body=body, IfNoneMatch="*")),
            "get": timed(args.n, lambda k: s3.get_object(Bucket=BUCKET, Key=f"b/{k}")["Body"].read()),
            "head": timed(args.n, lambda k: s3.head_object(Bucket=BUCKET, Key=f"b/{k}")),
        }
        try:
            import obstore
            from obstore.store import S3Store
        except ImportError:
            out["obstore"] = "not installed"
        else:
            store = S3Store(
                BUCKET,
                endpoint=weed.endpoint,
                access_key_id=ACCESS_KEY,
                secret_access_key=SECRET_KEY,
                region=REGION,
                client_options={"allow_http": True},
            )
            out["obstore"] = {
                "put_if_none_match": timed(args.n, lambda k: obstore.put(store, f"o/{k}", body, mode="create")),
                "get": timed(args.n, lambda k: obstore.get(store, f"o/{k}").bytes()),
                "head": timed(args.n, lambda k: obstore.head(store, f"o/{k}")),
            }
    print(json.dumps(out, indent=2))
    path = ROOT / "bench" / "results" / f"store-clients-{time.strftime('%Y%m%dT%H%M%SZ', time.gmtime())}.json"
    path.write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
