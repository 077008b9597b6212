#!/usr/bin/env bash
# A throwaway PostgreSQL server for the tuning tests: installs Debian's postgresql package if it is
# missing (as root: apt-get update once, then install), initialises a cluster in a folder owned by the
# unprivileged `postgres` user (the server refuses to run as root), starts it on a local port and
# creates an empty database. Prints the URL (for `--storage` and SB3_QIGMN_TEST_POSTGRES) on stdout.
#
#   bash scripts/postgres.sh start     # prints postgresql+psycopg://postgres@127.0.0.1:55432/qigmn
#   bash scripts/postgres.sh stop
#   bash scripts/postgres.sh status    # exit 0 when a server answers on the port
#
# PGPORT and PGDATA_DIR override the port (55432) and the cluster folder (/tmp/sb3-qigmn-pg).
set -euo pipefail
PORT="${PGPORT:-55432}"
DATA="${PGDATA_DIR:-/tmp/sb3-qigmn-pg}"
DB=qigmn
URL="postgresql+psycopg://postgres@127.0.0.1:${PORT}/${DB}"

log() { echo "postgres.sh: $*" >&2; }

pg_bin() {
    # The newest installed server's binaries (Debian keeps them out of PATH).
    local dir
    dir=$(ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -V | tail -n 1 || true)
    [ -n "$dir" ] && [ -x "$dir/pg_ctl" ] && echo "$dir"
}

install_server() {
    if [ -n "$(pg_bin)" ]; then
        return
    fi
    if [ "$(id -u)" != 0 ]; then
        log "PostgreSQL is not installed and this is not root: install Debian's postgresql package"
        exit 1
    fi
    log "installing Debian's postgresql package (apt-get update, then install)"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq >&2
    apt-get install -y -qq --no-install-recommends postgresql >&2
}

as_postgres() {
    if [ "$(id -un)" = postgres ]; then
        "$@"
    elif [ "$(id -u)" = 0 ]; then
        runuser -u postgres -- "$@"
    else
        log "run as root or as the postgres user"
        exit 1
    fi
}

start() {
    install_server
    local bin
    bin=$(pg_bin)
    if as_postgres "$bin/pg_isready" -q -h 127.0.0.1 -p "$PORT"; then
        log "server already running on port $PORT"
    else
        if [ ! -f "$DATA/PG_VERSION" ]; then
            log "initialising a cluster in $DATA"
            mkdir -p "$DATA"
            chown postgres: "$DATA" 2>/dev/null || true
            as_postgres "$bin/initdb" -D "$DATA" -U postgres -A trust -E UTF8 >/dev/null
        fi
        log "starting the server on 127.0.0.1:$PORT"
        # Only the loopback address; the socket in the data folder, so no system folder is needed.
        as_postgres "$bin/pg_ctl" -D "$DATA" -l "$DATA/server.log" -w -t 60 \
            -o "-c listen_addresses=127.0.0.1 -p $PORT -k $DATA -c max_connections=100" start >/dev/null
    fi
    if ! as_postgres "$bin/psql" -h 127.0.0.1 -p "$PORT" -U postgres -tAc \
        "SELECT 1 FROM pg_database WHERE datname = '$DB'" | grep -q 1; then
        as_postgres "$bin/createdb" -h 127.0.0.1 -p "$PORT" -U postgres "$DB"
    fi
    echo "$URL"
}

status() {
    # Exit 0 when a server answers on the port (used by .ci/run: it stops only a server it started).
    local bin
    bin=$(pg_bin) || exit 1
    "$bin/pg_isready" -q -h 127.0.0.1 -p "$PORT"
}

stop() {
    local bin
    bin=$(pg_bin) || exit 0
    if [ -f "$DATA/postmaster.pid" ]; then
        as_postgres "$bin/pg_ctl" -D "$DATA" -m fast -w stop >/dev/null
        log "stopped"
    fi
}

case "${1:-start}" in
    start) start ;;
    stop) stop ;;
    status) status ;;
    *) log "usage: $0 [start|stop|status]"; exit 2 ;;
esac
