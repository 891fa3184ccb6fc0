#!/usr/bin/env bash
# Smoke test of the Docker image: build (podman in the Docker format: its default
# OCI format drops the HEALTHCHECK, so `image inspect` must still show the
# Dockerfile's), start, health check, load a URDF and a
# DH robot, ask for a Jacobian, restart on the same data volume, check both
# robots are still there and the service does not run as root; then two
# containers of it on one object-store bucket (tests/docker_scaled.py).
#
#   bash tests/docker_smoke.sh
#   KINSERVE_SMOKE_IMAGE=localhost/kinserve:mine KINSERVE_TEST_PORTS=35000-35999 bash tests/docker_smoke.sh
#
# Uses `docker` where an engine answers; otherwise podman/buildah as
# ../shared/DOCKER.md describes (podman builds, run-image.sh runs), installing
# them with apt when missing. Needs root in the podman case. Exits non-zero on
# any failure.
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
shared=${KINSERVE_SHARED_DIR:-$repo/../shared}
image=${KINSERVE_SMOKE_IMAGE:-localhost/kinserve:smoke} # the tag it builds
data=$(mktemp -d /tmp/kinserve-smoke.XXXXXX)
chmod 777 "$data" # the image's user (uid 10001) writes here
trap 'rm -rf "$data"' EXIT # until cleanup below takes over
port=$(python3 "$repo/tests/ports.py") # KINSERVE_TEST_PORTS=35000-35999 keeps it (and docker_scaled.py's) in a range
url=http://127.0.0.1:$port
server_pid=""

say() { printf '== %s\n' "$*"; }
fail() { printf 'FAIL: %s\n' "$*" >&2; exit 1; }

if command -v docker >/dev/null && docker info >/dev/null 2>&1; then
  engine=docker
else
  engine=podman
  [[ -x $shared/docker/make-base-image.sh ]] || [[ -f $shared/docker/make-base-image.sh ]] ||
    fail "no Docker engine and no $shared/docker/make-base-image.sh"
  bash "$shared/docker/make-base-image.sh" # installs podman, buildah, debootstrap if missing
fi
say "engine: $engine"

stop_server() {
  if [[ $engine == docker ]]; then
    docker rm -f kinserve-smoke >/dev/null 2>&1 || true
  elif [[ -n $server_pid ]]; then
    # stop the server process itself; run-image.sh then returns and removes its container
    local listener
    listener=$(ss -ltnpH "sport = :$port" 2>/dev/null | grep -o 'pid=[0-9]*' | head -1 | cut -d= -f2 || true)
    [[ -n $listener ]] && kill "$listener" 2>/dev/null
    wait "$server_pid" 2>/dev/null || true
  fi
  server_pid=""
}
cleanup() { stop_server; rm -rf "$data"; }
trap cleanup EXIT

say "build"
start=$(date +%s)
if [[ $engine == docker ]]; then
  docker build -q -t "$image" "$repo" >/dev/null
  size=$(docker image inspect "$image" --format '{{.Size}}')
else
  podman build -q --format docker --isolation=chroot --network host -t "$image" "$repo" >/dev/null
  size=$(podman image inspect "$image" --format '{{.Size}}')
fi
say "built in $(( $(date +%s) - start )) s; image size $(( size / 1024 / 1024 )) MiB"

# the Dockerfile's HEALTHCHECK is in the image's configuration (an OCI-format build, podman's default, drops it)
healthcheck=$("$engine" image inspect "$image" --format '{{json .Config.Healthcheck}}')
python3 - "$healthcheck" "$repo/Dockerfile" <<'PY' || fail "the image lost the Dockerfile's HEALTHCHECK (build with --format docker): $healthcheck"
import json, re, sys
check = json.loads(sys.argv[1]) or {}
dockerfile = open(sys.argv[2]).read()
test = check.get("Test") or []
assert test[:1] == ["CMD"] and "/health" in test[-1], test
seconds = {"interval": "Interval", "timeout": "Timeout", "start-period": "StartPeriod"}
instruction = re.search(r"^HEALTHCHECK (.*)$", dockerfile, re.M).group(1)
flags = re.findall(r"--(interval|timeout|start-period|retries)=(\w+)", instruction)
assert len(flags) == 4, instruction
for flag, value in flags:
    if flag == "retries":
        assert check.get("Retries") == int(value), (flag, check)
    else:
        assert check.get(seconds[flag]) == int(value.removesuffix("s")) * 10**9, (flag, check)
PY
say "the image keeps the HEALTHCHECK"

start_server() {
  if [[ $engine == docker ]]; then
    docker run -d --name kinserve-smoke -p "$port:8000" -v "$data:/data" "$image" >/dev/null
  else
    "$shared/docker/run-image.sh" "$image" -v "$data:/data" -e "KINSERVE_PORT=$port" >"$data/server.log" 2>&1 &
    server_pid=$!
  fi
  local t0; t0=$(date +%s)
  until curl -fsS "$url/health" >/dev/null 2>&1; do
    (( $(date +%s) - t0 < 90 )) || { cat "$data/server.log" 2>/dev/null || true; fail "no /health within 90 s"; }
    sleep 0.5
  done
  say "up after $(( $(date +%s) - t0 )) s"
}

post() { curl -fsS "$url$1" -H 'content-type: application/json' -d "$2"; }

say "start"
start_server
if [[ $engine == docker ]]; then
  docker inspect --format '{{.State.Health.Status}}' kinserve-smoke >/dev/null
  uid=$(docker exec kinserve-smoke id -u)
else
  "$shared/docker/run-image.sh" --healthcheck "$image" -e "KINSERVE_PORT=$port" || fail "HEALTHCHECK command failed"
  say "HEALTHCHECK passes"
  pid=$(ss -ltnpH "sport = :$port" | grep -o 'pid=[0-9]*' | head -1 | cut -d= -f2)
  [[ -n $pid ]] || fail "no process listens on $port"
  uid=$(awk '/^Uid:/ {print $2}' "/proc/$pid/status")
fi
[[ $uid != 0 ]] || fail "the service runs as root"
say "service runs as uid $uid"

urdf='<robot name="smoke"><link name="base"/><link name="l1"/><link name="tip"/><joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint><joint name="j2" type="fixed"><parent link="l1"/><child link="tip"/><origin xyz="0.5 0 0"/></joint></robot>'
urdf_id=$(post /robots "{\"urdf\": $(python3 -c 'import json,sys; print(json.dumps(sys.argv[1]))' "$urdf"), \"tip_frame\": \"tip\"}" |
  python3 -c 'import json,sys; print(json.load(sys.stdin)["id"])')
dh_id=$(post /robots '{"dh": {"name": "planar2", "links": [{"a": 1, "alpha": 0}, {"a": 1, "alpha": 0}]}}' |
  python3 -c 'import json,sys; print(json.load(sys.stdin)["id"])')
say "loaded $urdf_id and $dh_id"

post "/robots/$urdf_id/jacobian" '{"q": [0]}' | python3 -c '
import json, sys
J = json.load(sys.stdin)["jacobian"]
assert [row[0] for row in J] == [0, 0.5, 0, 0, 0, 1], J'
post "/robots/$dh_id/jacobian" '{"q": [0, 0]}' | python3 -c '
import json, sys
J = json.load(sys.stdin)["jacobian"]
assert [round(row[0], 12) for row in J] == [0, 2, 0, 0, 0, 1], J'
post /robots/puma560/jacobian '{"q": [0, 0.7854, 3.1416, 0, 0.7854, 0]}' | python3 -c '
import json, sys
J = json.load(sys.stdin)["jacobian"]
assert abs(J[0][0] - 0.15005) < 1e-4 and abs(J[1][0] - 0.5963) < 1e-4, J'
say "Jacobians are right"

# a big IK batch twice: the first starts the IK worker processes (KINSERVE_IK_PROCESSES), the second is shared with them
python3 - "$url" <<'PY' || fail "IK batches in the image"
import json, sys, time, urllib.request
url = sys.argv[1]
def post(path, body):
    request = urllib.request.Request(url + path, json.dumps(body).encode(), {"content-type": "application/json"})
    return json.load(urllib.request.urlopen(request, timeout=120))
qs = [[0.1 * (k % 7) - 0.3, -1.0 + 0.01 * k, 1.0, 0.2, 0.3 + 0.002 * k, 0.0] for k in range(200)]
poses = post("/robots/ur5/fk", {"qs": qs, "frames": ["tool0"]})["poses"]
targets = [{"matrix": p["tool0"]["matrix"]} for p in poses]
first = post("/robots/ur5/ik", {"targets": targets})
time.sleep(3)
second = post("/robots/ur5/ik", {"targets": targets})
assert first["q"] == second["q"], "the shared batch answered differently"
assert sum(second["success"]) >= 198, sum(second["success"])
PY
log_text() { if [[ $engine == docker ]]; then docker logs kinserve-smoke 2>&1; else cat "$data/server.log"; fi; }
if log_text | grep -q "IK worker processes unavailable"; then log_text | tail -20; fail "the IK worker processes did not run in the image"; fi
say "IK batches of 200 are solved alike with the worker processes"

# the page's 3D view: a built-in's URDF and every visual mesh it names are in the image (scripts/prune_meshes.py)
curl -fsS "$url/robots/panda/urdf" | python3 -c '
import sys, xml.etree.ElementTree as ET
uris = {m.get("filename") for m in ET.fromstring(sys.stdin.read()).iterfind(".//visual/geometry/mesh")}
print("\n".join(sorted(u.removeprefix("package://") for u in uris)))' | while read -r mesh; do
  curl -fsS -o /dev/null "$url/robots/panda/meshes/$mesh" || fail "the image lacks the panda mesh $mesh"
done
# its collision meshes too (the page's collision geometry), and nothing its URDF does not name
[[ $(curl -s -o /dev/null -w '%{http_code}' "$url/robots/panda/meshes/example-robot-data/robots/panda_description/meshes/collision/hand.stl") == 200 ]] ||
  fail "the panda's collision mesh is not served"
[[ $(curl -s -o /dev/null -w '%{http_code}' "$url/robots/panda/meshes/example-robot-data/robots/ur_description/meshes/ur5/visual/base.dae") == 404 ]] ||
  fail "a mesh the panda's URDF does not name is served"
say "the panda's URDF, visual and collision meshes are served"

say "restart on the same data volume"
stop_server
start_server
ids=$(curl -fsS "$url/robots" | python3 -c 'import json,sys; print(" ".join(sorted(r["id"] for r in json.load(sys.stdin))))')
expected=$(printf '%s\n' "$urdf_id" "$dh_id" | sort | tr '\n' ' ' | sed 's/ $//')
[[ $ids == "$expected" ]] || fail "after restart the robots are [$ids], expected [$expected]"
post "/robots/$urdf_id/fk" '{"q": [0.3]}' >/dev/null
say "both robots survived the restart"
stop_server

say "scaled out: two containers of the image on one SeaweedFS bucket"
if [[ $engine == docker ]]; then
  python3 "$repo/tests/docker_scaled.py" docker "$image"
else
  python3 "$repo/tests/docker_scaled.py" "$shared/docker/run-image.sh" "$image"
fi
echo "docker smoke: 1 passed, 0 failed"
