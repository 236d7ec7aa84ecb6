#!/usr/bin/env bash
# The compose cluster, run for real: builds the daemon image, brings up
# deploy/docker-compose.yml (a coordinator and 7 nodes) under a project and
# port of its own, renders two shared scenes through it and compares them
# bit for bit with the embedded render, SIGKILLs one node's process, checks
# that its restart policy brings it back and that the cluster refills it
# (the next image identical again), checks `treeray status`, and removes
# what it made (containers, network, image; dockerd if it started it). The
# base images (deploy/make-base-image.sh) stay, as installed packages do.
#   tests/docker/compose_test.sh BIN_DIR SOURCE_DIR
# Exit 77 (skipped) where docker cannot be installed or dockerd cannot run.
# Every wait is bounded; the only ports are loopback and the compose network.
set -euo pipefail
bin="$(cd "$1" && pwd)"
src="$(cd "$2" && pwd)"
started=$(date +%s)
say() { echo "[compose_test +$(($(date +%s) - started))s] $*"; }
skip() {
  echo "skipped: $*"
  # In CI a skip is a failure: the run must show the cluster ran.
  if [ "${CI:-}" = true ]; then echo "compose test: CI=true, so a skip fails the run" >&2; exit 1; fi
  exit 77
}

# --- docker itself -------------------------------------------------------
[ "$(id -u)" -eq 0 ] || skip "needs root (to install and start dockerd)"
missing=()
command -v dockerd > /dev/null || missing+=(docker.io)
command -v docker-compose > /dev/null || missing+=(docker-compose)
command -v debootstrap > /dev/null || missing+=(debootstrap)
if [ ${#missing[@]} -gt 0 ]; then
  say "installing ${missing[*]}"
  DEBIAN_FRONTEND=noninteractive timeout 600 apt-get install -y -qq --no-install-recommends "${missing[@]}" \
      > /dev/null 2>&1 || skip "could not install ${missing[*]} with apt-get"
fi
export DOCKER_BUILDKIT=0  # the classic builder: no buildx plugin needed
work="$(mktemp -d /var/tmp/treeray-compose.XXXXXX)"
dockerd_pid=""
if ! docker info > /dev/null 2>&1; then
  say "starting dockerd"
  dockerd > "$work/dockerd.log" 2>&1 &
  dockerd_pid=$!
  for _ in $(seq 60); do docker info > /dev/null 2>&1 && break; sleep 0.5; done
  docker info > /dev/null 2>&1 || { tail -5 "$work/dockerd.log"; skip "dockerd does not start here"; }
fi

project="treeray-test-$$"
tag="treeray:compose-test-$$"
port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
compose_files=(-f "$src/deploy/docker-compose.yml")
compose() {  # bounded: no compose command may hang the test
  TREERAY_IMAGE="$tag" TREERAY_PORT="$port" TREERAY_CERTS="$work/certs" timeout 300 \
    docker-compose -p "$project" "${compose_files[@]}" "$@"
}
cli_args=()  # the CLI's TLS and token flags, once the cluster has them
cleanup() {
  set +e
  compose down -v --remove-orphans > /dev/null 2>&1
  docker rmi -f "$tag" > /dev/null 2>&1
  docker image prune -f --filter label=treeray.stage=build > /dev/null 2>&1
  if [ -n "$dockerd_pid" ]; then kill "$dockerd_pid"; wait "$dockerd_pid" 2> /dev/null; fi
  rm -rf "$work"
}
trap cleanup EXIT

# --- the image -------------------------------------------------------------
say "base images"
timeout 900 bash "$src/deploy/make-base-image.sh"
say "building $tag"
timeout 2400 docker build -q -f "$src/deploy/Dockerfile" -t "$tag" "$src" > /dev/null
size=$(docker image inspect -f '{{.Size}}' "$tag")
say "image $tag: $((size / 1000000)) MB"
[ "$size" -le 300000000 ] || { echo "FAIL: the daemon image is $size bytes, over 300 MB"; exit 1; }

# --- the cluster -----------------------------------------------------------
coordinator="127.0.0.1:$port"
wait_healthy() {  # until `treeray status` says every slot is ok, at most $1 s
  local until=$(($(date +%s) + $1))
  while ! timeout 30 "$bin/treeray" status --coordinator "$coordinator" "${cli_args[@]}" > "$work/status" 2>&1; do
    if [ "$(date +%s)" -ge "$until" ]; then
      cat "$work/status"
      compose ps
      compose logs --tail 20
      echo "FAIL: the cluster is not healthy after $1 s"
      exit 1
    fi
    sleep 1
  done
}
say "up (coordinator on $coordinator)"
compose up -d --no-build > "$work/up.log" 2>&1 || { cat "$work/up.log"; echo "FAIL: compose up"; exit 1; }
wait_healthy 120
say "healthy: $(head -1 "$work/status")"

render_both() {  # SCENE TAG: the cluster's image must equal the embedded one
  local scene="$src/scenes/$1.json"
  timeout 300 "$bin/treeray" render "$scene" -o "$work/$1_$2_cluster.pfm" --coordinator "$coordinator" \
      "${cli_args[@]}" > "$work/render.log" 2>&1 ||
    { cat "$work/render.log"; echo "FAIL: $1 through the compose cluster ($2)"; exit 1; }
  [ -f "$work/$1_embedded.pfm" ] || timeout 300 "$bin/treeray" render "$scene" -o "$work/$1_embedded.pfm" > /dev/null 2>&1
  cmp -s "$work/$1_$2_cluster.pfm" "$work/$1_embedded.pfm" ||
    { echo "FAIL: $1 ($2): the compose cluster's image differs from the embedded render"; exit 1; }
  say "$1 ($2): identical to the embedded render"
}
render_both bunny before
render_both spheres before

# --- a node's process SIGKILLed ---------------------------------------------
victim=node3
cid=$(compose ps -q "$victim")
pid=$(docker inspect -f '{{.State.Pid}}' "$cid")
restarts=$(docker inspect -f '{{.RestartCount}}' "$cid")
say "SIGKILL $victim (pid $pid on the host)"
kill -KILL "$pid"
until=$(($(date +%s) + 60))
while [ "$(docker inspect -f '{{.RestartCount}}' "$cid")" -le "$restarts" ]; do
  [ "$(date +%s)" -lt "$until" ] || { echo "FAIL: $victim was not restarted within 60 s"; exit 1; }
  sleep 0.5
done
say "$victim restarted by its policy"
wait_healthy 60
render_both bunny after-kill
grep -q "^3 .* ok$" "$work/status" || { cat "$work/status"; echo "FAIL: slot 3 is not back"; exit 1; }
timeout 30 "$bin/treeray" status --coordinator "$coordinator" > "$work/status"
grep -q "^7 of 7 slots registered; scene loaded" "$work/status" ||
  { cat "$work/status"; echo "FAIL: treeray status does not show 7 slots and the scene"; exit 1; }
awk 'NR > 2 && $4 == 0 { bad = 1 } END { exit bad }' "$work/status" ||
  { cat "$work/status"; echo "FAIL: a slot holds no elements after the refill"; exit 1; }
cat "$work/status"

# --- the same cluster with TLS and a token (deploy/docker-compose.tls.yml) ---
say "TLS: a test CA (deploy/make-certs.sh) and the cluster again with its secrets"
# Keys readable by the image's user alone (uid 10001), as compose's file
# secrets keep the host's owner and mode.
bash "$src/deploy/make-certs.sh" "$work/certs" --owner 10001 > /dev/null
compose down > /dev/null 2>&1
compose_files+=(-f "$src/deploy/docker-compose.tls.yml")
compose up -d --no-build > "$work/up.log" 2>&1 || { cat "$work/up.log"; echo "FAIL: compose up with TLS"; exit 1; }
cli_args=(--tls-ca "$work/certs/ca.pem" --token-file "$work/certs/token")
wait_healthy 120
say "TLS cluster healthy: $(head -1 "$work/status")"
render_both bunny tls
if timeout 30 "$bin/treeray" status --coordinator "$coordinator" > "$work/plain" 2>&1 ||
   ! grep -q "TLS" "$work/plain"; then
  cat "$work/plain"; echo "FAIL: a plaintext client was not refused naming TLS"; exit 1
fi
say "plaintext refused: $(tail -1 "$work/plain" | cut -c1-120)"
for c in $(compose ps -q); do
  h=$(docker inspect -f '{{.State.Health.Status}}' "$c" 2> /dev/null || echo none)
  [ "$h" != unhealthy ] || { compose ps; echo "FAIL: a container's TLS health check fails"; exit 1; }
done
say "passed"
