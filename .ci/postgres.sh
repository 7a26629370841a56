#!/usr/bin/env bash
# A throwaway PostgreSQL cluster on localhost for the sweep's database test.
#   source .ci/postgres.sh start   # exports HAPTIC_GYM_TEST_POSTGRES (a URL)
#   .ci/postgres.sh stop DATA_DIR
# The server refuses to run as root: as root it runs as the postgres user.
set -euo pipefail
bin=$(ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -V | tail -n 1)
as_owner() { if [ "$(id -u)" = 0 ]; then runuser -u postgres -- "$@"; else "$@"; fi; }
case "${1:-}" in
  start)
    data=$(mktemp -d /tmp/haptic-gym-pg.XXXXXX)
    [ "$(id -u)" = 0 ] && chown postgres "$data"
    port=${HAPTIC_GYM_PG_PORT:-54329}
    as_owner "$bin/initdb" -D "$data" -A trust -U postgres >/dev/null
    as_owner "$bin/pg_ctl" -D "$data" -l "$data/server.log" -w \
      -o "-p $port -k $data -c listen_addresses=localhost" start >/dev/null
    as_owner "$bin/createdb" -h localhost -p "$port" -U postgres optuna
    export HAPTIC_GYM_TEST_POSTGRES="postgresql://postgres@localhost:$port/optuna"
    export HAPTIC_GYM_PG_DATA="$data"
    ;;
  stop)
    as_owner "$bin/pg_ctl" -D "$2" -m fast -w stop >/dev/null || true
    rm -rf "$2"
    ;;
  *) echo "usage: source .ci/postgres.sh start | .ci/postgres.sh stop DATA_DIR" >&2; exit 2 ;;
esac
