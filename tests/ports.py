"""Free loopback ports for the servers tests start; standard library only (tests/docker_smoke.sh runs it as a script).

On a machine shared with others, ``KINSERVE_TEST_PORTS=35000-35999`` keeps them in that range.

    python3 tests/ports.py [N]    # prints N free ports (default 1), one a line
"""

from __future__ import annotations

import os
import random
import socket
import sys
from collections.abc import Iterable


def loopback_ports(candidates: Iterable[int], n: int = 1) -> list[int]:
    """The first ``n`` distinct ports of ``candidates`` free now on 127.0.0.1 (a 0 lets the kernel pick one)."""
    sockets: list[socket.socket] = []
    try:
        for port in candidates:
            s = socket.socket()
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                s.close()
                continue
            sockets.append(s)
            if len(sockets) == n:
                return [int(s.getsockname()[1]) for s in sockets]
        raise RuntimeError(f"fewer than {n} free ports among the candidates")
    finally:
        for s in sockets:
            s.close()


def free_ports(n: int) -> list[int]:
    """``n`` distinct ports free now on 127.0.0.1: any, or from ``KINSERVE_TEST_PORTS`` ("LOW-HIGH") if set."""
    span = os.environ.get("KINSERVE_TEST_PORTS")
    if not span:
        return loopback_ports([0] * n, n)  # the kernel picks
    low, _, high = span.partition("-")
    candidates = list(range(int(low), int(high or low) + 1))
    random.shuffle(candidates)  # two runs at once seldom try the same ports first
    return loopback_ports(candidates, n)


def free_port() -> int:
    return free_ports(1)[0]


if __name__ == "__main__":
    print(*free_ports(int(sys.argv[1]) if len(sys.argv) > 1 else 1), sep="\n")
