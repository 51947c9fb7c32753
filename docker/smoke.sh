#!/usr/bin/env bash
# docker/smoke.sh: build the omnitwin image and run it for real, then the compose topology.
#
#   bash docker/smoke.sh [--keep-base]
#
# 1. A container runtime: the one DOCKER_HOST (or the default socket) points at, if it
#    answers; else a private dockerd that this script starts (root and Debian's docker.io
#    needed) on its own socket, data root and exec root, with --iptables=false and
#    --bridge=none (it leaves the host's firewall and docker0 alone), and stops at the end.
# 2. The base image, python:3.11-slim-bookworm: pulled if the registry answers; else a
#    stand-in made with debootstrap (Debian bookworm, whose Python is 3.11; pip, the host's CA
#    bundle so that pip trusts what this host trusts), imported and tagged as that image.
#    --keep-base keeps the stand-in's rootfs tarball in ~/.cache/omnitwin/smoke for next time.
# 3. docker build (BuildKit if buildx is there, else the legacy builder), --network host.
# 4. Two containers, each with a read-only root: one with --tmpfs /tmp (the documented way:
#    the compiled kernels are copied there), one with none, another uid and another endpoint
#    (OMNITWIN_LISTEN=tcp/0.0.0.0:9000: the health check must follow it; the kernels compile
#    in memory). Checked from the host: the health checks say healthy, `omnitwin ls` through
#    each published loopback port lists robot0, the user is not root, the root cannot be
#    written, and `docker stop` ends it, exit code 0, in under 2 s.
# 5. docker/compose.yaml (Compose v2, or v1 1.29): certs, router (eclipse/zenoh, or a stand-in
#    from docker/zenoh-router.Dockerfile when it cannot be pulled), the twin in hardware mode
#    and the bridge, secure profile; checked from the host through the router over TLS with
#    the certs' observer identity (robot0 with its bridge), and refused without it.
#
# Prints one line per step and a one-line verdict; exit 0 if it passed, 1 if it failed, 77 if
# no runtime could be had (skipped). Everything it made is removed on every way out. Needs
# bash and python3 on the host (free ports, JSON), and the repository's .venv (else an
# `omnitwin` on PATH, else the image itself on the host network) for the host's checks.
set -euo pipefail

ROOT=$(cd "$(dirname "$0")/.." && pwd)
BASE=python:3.11-slim-bookworm
ROUTER_IMAGE=eclipse/zenoh:1.10.2
KEEP_BASE=0
for arg in "$@"; do
    case "$arg" in
        --keep-base) KEEP_BASE=1 ;;
        -h|--help) sed -n '2,25p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
        *) echo "docker/smoke.sh: unknown option $arg (see --help)" >&2; exit 2 ;;
    esac
done

WORK=$(mktemp -d /tmp/otsmoke.XXXXXX)
PROJECT=$(basename "$WORK" | tr 'A-Z' 'a-z' | tr -dc 'a-z0-9')
TAG="omnitwin-smoke:$PROJECT"
DOCKERD_PID=""
MADE_IMAGES=()
CONTAINERS=()
NETWORK=""
COMPOSE=()
COMPOSE_UP=0

say() { echo "smoke: $*"; }
fail() { echo "docker/smoke.sh: FAIL: $*" >&2; exit 1; }
skip() { echo "docker/smoke.sh: SKIPPED: $*"; exit 77; }

cleanup() {
    local code=$?
    trap - EXIT INT TERM
    set +e
    if [ "$COMPOSE_UP" = 1 ]; then
        compose down -v --remove-orphans >/dev/null 2>&1
    fi
    for c in "${CONTAINERS[@]}"; do docker rm -f "$c" >/dev/null 2>&1; done
    [ -n "$NETWORK" ] && docker network rm "$NETWORK" >/dev/null 2>&1
    if [ -n "$DOCKERD_PID" ]; then  # its images and volumes live in $WORK and go with it
        kill -TERM "$DOCKERD_PID" 2>/dev/null
        for _ in $(seq 300); do kill -0 "$DOCKERD_PID" 2>/dev/null || break; sleep 0.1; done
        kill -KILL "$DOCKERD_PID" 2>/dev/null
        grep -o " $WORK[^ ]*" /proc/mounts | sort -r | xargs -r -n1 umount -l 2>/dev/null
    else
        for image in "${MADE_IMAGES[@]}"; do docker rmi -f "$image" >/dev/null 2>&1; done
    fi
    rm -rf "$WORK"
    exit "$code"
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

# -- 1. a runtime ------------------------------------------------------------------------
command -v docker >/dev/null || skip "no docker client (apt-get install docker.io)"
if timeout 20 docker info >/dev/null 2>&1; then
    say "runtime: the running one ($(docker version -f '{{.Server.Version}}' 2>/dev/null))"
else
    [ "$(id -u)" = 0 ] || skip "no container runtime answers, and only root can start one here"
    command -v dockerd >/dev/null || skip "no container runtime answers, and no dockerd to start (apt-get install docker.io)"
    export DOCKER_HOST="unix://$WORK/docker.sock"
    dockerd --host "$DOCKER_HOST" --data-root "$WORK/data" --exec-root "$WORK/exec" --pidfile "$WORK/dockerd.pid" \
        --iptables=false --bridge=none >"$WORK/dockerd.log" 2>&1 &
    DOCKERD_PID=$!
    for _ in $(seq 600); do
        timeout 5 docker info >/dev/null 2>&1 && break
        kill -0 "$DOCKERD_PID" 2>/dev/null || skip "dockerd could not start: $(tail -n 3 "$WORK/dockerd.log" | tr '\n' ' ')"
        sleep 0.1
    done
    timeout 5 docker info >/dev/null 2>&1 || skip "dockerd did not answer within 60 s"
    say "runtime: dockerd $(docker version -f '{{.Server.Version}}') started on $DOCKER_HOST (--iptables=false --bridge=none)"
fi

# The host's own omnitwin checks the containers from outside (else one on the host network).
if [ -x "$ROOT/.venv/bin/omnitwin" ]; then
    host_omnitwin() { "$ROOT/.venv/bin/omnitwin" "$@"; }
elif command -v omnitwin >/dev/null; then
    host_omnitwin() { omnitwin "$@"; }
else
    host_omnitwin() {
        docker run --rm --network host --user "$(id -u)" -v "$WORK:$WORK:ro" --entrypoint omnitwin "$TAG" "$@"
    }
fi

free_port() {
    python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'
}

# -- 2. the base image -------------------------------------------------------------------
if docker image inspect "$BASE" >/dev/null 2>&1; then
    say "base: $BASE, present"
elif timeout 300 docker pull -q "$BASE" >/dev/null 2>&1; then
    say "base: $BASE, pulled"
    MADE_IMAGES+=("$BASE")
else
    cache="${XDG_CACHE_HOME:-$HOME/.cache}/omnitwin/smoke/bookworm-python3.11.tar"
    if [ "$KEEP_BASE" = 1 ] && [ -s "$cache" ]; then
        tarball=$cache
        say "base: $BASE cannot be pulled; the stand-in from $cache"
    else
        [ "$(id -u)" = 0 ] && command -v debootstrap >/dev/null ||
            fail "$BASE cannot be pulled, and a stand-in needs root and debootstrap (apt-get install debootstrap)"
        say "base: $BASE cannot be pulled; making a stand-in with debootstrap (Debian bookworm)"
        start=$SECONDS
        rootfs="$WORK/rootfs"
        timeout 900 debootstrap --variant=minbase --include=python3,python3-pip,python-is-python3,ca-certificates \
            bookworm "$rootfs" http://deb.debian.org/debian >"$WORK/debootstrap.log" 2>&1 ||
            fail "debootstrap: $(tail -n 3 "$WORK/debootstrap.log" | tr '\n' ' ')"
        rm -f "$rootfs"/usr/lib/python3.*/EXTERNALLY-MANAGED  # an image's Python is the image's own
        [ -s /etc/ssl/certs/ca-certificates.crt ] && cp /etc/ssl/certs/ca-certificates.crt "$rootfs/etc/ssl/certs/"
        rm -rf "$rootfs"/var/cache/apt/archives/*.deb "$rootfs"/var/lib/apt/lists/*
        tarball="$WORK/rootfs.tar"
        tar -C "$rootfs" -cf "$tarball" .
        rm -rf "$rootfs"
        if [ "$KEEP_BASE" = 1 ]; then mkdir -p "$(dirname "$cache")" && cp "$tarball" "$cache"; fi
        say "base: stand-in made in $((SECONDS - start)) s"
    fi
    docker import -c 'ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' -c 'ENV LANG=C.UTF-8' \
        -c 'ENV PIP_CERT=/etc/ssl/certs/ca-certificates.crt' -c 'CMD ["python3"]' "$tarball" "$BASE" >/dev/null
    MADE_IMAGES+=("$BASE")
fi

# -- 3. the build ------------------------------------------------------------------------
if docker buildx version >/dev/null 2>&1; then
    builder="BuildKit"; export DOCKER_BUILDKIT=1
else
    builder="the legacy builder (no buildx)"; export DOCKER_BUILDKIT=0
fi
say "build: docker/Dockerfile with $builder"
start=$SECONDS
MADE_IMAGES+=("$TAG")
(cd "$ROOT" && timeout 1200 docker build --network host --pull=false -f docker/Dockerfile -t "$TAG" . ) \
    >"$WORK/build.log" 2>&1 || fail "docker build: $(tail -n 5 "$WORK/build.log" | tr '\n' ' ')"
BUILD_S=$((SECONDS - start))
SIZE_MB=$(( $(docker image inspect -f '{{.Size}}' "$TAG") / 1000000 ))
context=$(grep -o 'Sending build context to Docker daemon *[0-9.]*[kMG]*B' "$WORK/build.log" | awk '{print $NF}' || true)
say "build: ${BUILD_S} s, image ${SIZE_MB} MB${context:+, context $context}"

# -- 4. the containers -------------------------------------------------------------------
NETWORK="${PROJECT}net"
docker network create "$NETWORK" >/dev/null
PORT_A=$(free_port)
PORT_B=$(free_port)
A="${PROJECT}a"
B="${PROJECT}b"
CONTAINERS+=("$A" "$B")
start=$SECONDS
docker run -d --name "$A" --network "$NETWORK" -p "127.0.0.1:$PORT_A:7447" --read-only --tmpfs /tmp "$TAG" >/dev/null
docker run -d --name "$B" --network "$NETWORK" -p "127.0.0.1:$PORT_B:9000" -e OMNITWIN_LISTEN=tcp/0.0.0.0:9000 \
    --read-only --user 12345 "$TAG" >/dev/null

wait_healthy() {  # container, seconds: the health status once it is not "starting"
    local status
    for _ in $(seq "$(( $2 * 5 ))"); do
        status=$(docker inspect -f '{{if .State.Health}}{{.State.Health.Status}}{{else}}none{{end}} {{.State.Status}}' "$1")
        case "$status" in
            "healthy running") echo healthy; return 0 ;;
            unhealthy*|*exited*|*dead*) echo "$status"; return 1 ;;
        esac
        sleep 0.2
    done
    echo "still $status after $2 s"; return 1
}
status=$(wait_healthy "$A" 180) || fail "container (read-only, --tmpfs /tmp): $status; $(docker logs "$A" 2>&1 | tail -n 5 | tr '\n' ' ')"
HEALTHY_S=$((SECONDS - start))
status=$(wait_healthy "$B" 180) ||
    fail "container (read-only, uid 12345, port 9000): $status; $(docker logs "$B" 2>&1 | tail -n 5 | tr '\n' ' ')"
say "run: healthy after ${HEALTHY_S} s (read-only root, --tmpfs /tmp); also healthy with no tmpfs as uid 12345" \
    "on OMNITWIN_LISTEN=tcp/0.0.0.0:9000"

listing=$(host_omnitwin ls --connect "tcp/127.0.0.1:$PORT_A" --json) || fail "omnitwin ls from the host: $listing"
grep -q '"robot": "robot0"' <<<"$listing" || fail "omnitwin ls from the host does not list robot0: $listing"
listing=$(host_omnitwin ls --connect "tcp/127.0.0.1:$PORT_B" --json) || fail "omnitwin ls of the port-9000 twin: $listing"
grep -q '"robot": "robot0"' <<<"$listing" || fail "the twin on port 9000 does not list robot0: $listing"
USER_ID=$(docker exec "$A" id -u)
[ "$USER_ID" != 0 ] || fail "the container runs as root"
[ "$(docker inspect -f '{{.HostConfig.ReadonlyRootfs}}' "$A")" = true ] || fail "the root file system is writable"
if docker exec "$A" sh -c 'echo x > /probe' 2>/dev/null; then fail "the container could write its root file system"; fi
# (the logs read whole first: with pipefail, `docker logs | grep -q` fails when grep stops reading early)
logs_a=$(docker logs "$A" 2>&1)
logs_b=$(docker logs "$B" 2>&1)
grep -q "compile in memory" <<<"$logs_a" && fail "with --tmpfs /tmp the kernels were compiled in memory, not copied"
# copied, not compiled again: the copies keep the image's files' times (shutil.copy2), a compile would not
docker exec "$A" sh -ec 'seed=$(ls -d /var/cache/omnitwin/numba-*); copy=/tmp/omnitwin-$(id -u)/${seed##*/}; n=0
    for f in $(cd "$seed" && find . -name "*.nbi"); do
        [ "$(stat -c %Y "$seed/$f")" = "$(stat -c %Y "$copy/$f")" ]; n=$((n + 1))
    done; [ "$n" -gt 0 ]' || fail "with --tmpfs /tmp the image's compiled kernels were not the ones loaded"
grep -q "compile in memory" <<<"$logs_b" || fail "with no writable directory, the log does not say the kernels compile in memory"
say "run: robot0 listed from the host on 127.0.0.1:$PORT_A; uid $USER_ID; root file system read-only; the image's kernels copied to /tmp"
start_ns=$(date +%s%N)
docker stop -t 10 "$A" >/dev/null
STOP_MS=$(( ($(date +%s%N) - start_ns) / 1000000 ))
code=$(docker inspect -f '{{.State.ExitCode}}' "$A")
[ "$code" = 0 ] || fail "exit code $code after docker stop: $(docker logs "$A" 2>&1 | tail -n 3 | tr '\n' ' ')"
[ "$STOP_MS" -lt 2000 ] || fail "docker stop took $STOP_MS ms (2000 at most)"
STOP_S=$(printf '%d.%02d' $((STOP_MS / 1000)) $((STOP_MS % 1000 / 10)))
say "run: docker stop ended it in $STOP_S s, exit code 0"
docker rm -f "$A" "$B" >/dev/null
docker network rm "$NETWORK" >/dev/null
NETWORK=""

# -- 5. the compose topology -------------------------------------------------------------
if docker compose version >/dev/null 2>&1; then
    COMPOSE=(docker compose); compose_name="Compose $(docker compose version --short 2>/dev/null)"
elif command -v docker-compose >/dev/null; then
    COMPOSE=(docker-compose); compose_name="docker-compose $(docker-compose version --short 2>/dev/null)"
else
    echo "docker/smoke.sh: PASS (compose topology SKIPPED: no Compose; apt-get install docker-compose):" \
         "build ${BUILD_S} s, image ${SIZE_MB} MB, healthy after ${HEALTHY_S} s, uid ${USER_ID}, stop ${STOP_S} s"
    exit 0
fi
ZPORT=$(free_port)
VPORT=$(free_port)
compose() {
    timeout 600 env OMNITWIN_IMAGE="$TAG" OMNITWIN_ZENOH_PORT="$ZPORT" OMNITWIN_VIEWER_PORT="$VPORT" \
        "${COMPOSE[@]}" -f "$ROOT/docker/compose.yaml" -p "$PROJECT" "$@"
}
if docker image inspect "$ROUTER_IMAGE" >/dev/null 2>&1; then
    router="$ROUTER_IMAGE (present)"
elif timeout 300 docker pull -q "$ROUTER_IMAGE" >/dev/null 2>&1; then
    router="$ROUTER_IMAGE (pulled)"; MADE_IMAGES+=("$ROUTER_IMAGE")
else
    MADE_IMAGES+=("$ROUTER_IMAGE")
    docker build -q --build-arg "BASE=$TAG" -t "$ROUTER_IMAGE" - <"$ROOT/docker/zenoh-router.Dockerfile" \
        >"$WORK/router-build.log" 2>&1 || fail "the router stand-in did not build: $(tail -n 3 "$WORK/router-build.log")"
    router="a stand-in for $ROUTER_IMAGE (omnitwin router)"
fi
say "compose: $compose_name; router: $router"
COMPOSE_UP=1
start=$SECONDS
compose up -d --no-build >"$WORK/compose.log" 2>&1 || fail "compose up: $(tail -n 5 "$WORK/compose.log" | tr '\n' ' ')"
container_of() {
    local id
    id=$(docker ps -aq --filter "label=com.docker.compose.project=$PROJECT" --filter "label=com.docker.compose.service=$1")
    [ -n "$id" ] || fail "compose made no $1 container: $(tail -n 5 "$WORK/compose.log" | tr '\n' ' ')"
    echo "$id"
}
for service in twin bridge; do
    id=$(container_of "$service")
    status=$(wait_healthy "$id" 240) ||
        fail "compose $service: $status; $(compose logs --tail 5 "$service" 2>&1 | tr '\n' ' ')"
done
COMPOSE_S=$((SECONDS - start))
docker cp "$(container_of certs):/certs" "$WORK/certs"
listing=$(host_omnitwin ls --connect "tls/127.0.0.1:$ZPORT" --secure "$WORK/certs" --json) ||
    fail "omnitwin ls through the router: $listing"
python3 - "$listing" <<'EOF' || fail "through the router: robot0 in hardware mode with its bridge was not listed: $listing"
import json, sys
rows = json.loads(sys.argv[1])["robots"]
sys.exit(0 if any(r["robot"] == "robot0" and r["bridge"] and r["mode"] == "hardware" for r in rows) else 1)
EOF
if host_omnitwin ls --connect "tcp/127.0.0.1:$ZPORT" --timeout 2 >/dev/null 2>&1; then
    fail "the router let in a session without a certificate"
fi
say "compose: twin and bridge healthy after ${COMPOSE_S} s; robot0 (hardware, bridge up) listed through the router on tls/127.0.0.1:$ZPORT; refused without a certificate"
compose down -v --remove-orphans >/dev/null 2>&1
COMPOSE_UP=0

echo "docker/smoke.sh: PASS: build ${BUILD_S} s, image ${SIZE_MB} MB, healthy after ${HEALTHY_S} s (read-only root)," \
     "uid ${USER_ID}, docker stop ${STOP_S} s; compose ($compose_name): router, twin (hardware, secure) and bridge" \
     "serving through the router in ${COMPOSE_S} s"
