#!/usr/bin/env bash
# A throwaway PostgreSQL cluster on a loopback port, for the store suite and the service tests
# on Postgres (issue 16). Debian's packages: installed here if missing.
#   .ci/postgres.sh start DIR PORT   initdb in DIR (as the postgres user), start on 127.0.0.1:PORT
#   .ci/postgres.sh stop DIR         stop it (DIR is left for the caller to delete)
# The cluster trusts loopback connections (`--auth=trust`): it lives as long as one CI run.
set -euo pipefail
cmd=${1:?start or stop}
dir=${2:?the cluster directory}

bindir() {
    local pg_config
    pg_config=$(ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -V | tail -1)
    [ -n "$pg_config" ] || { echo "no PostgreSQL in /usr/lib/postgresql" >&2; exit 1; }
    echo "$pg_config"
}

as_postgres() {
    if [ "$(id -u)" = 0 ]; then
        runuser -u postgres -- "$@"
    else
        "$@"
    fi
}

case "$cmd" in
start)
    port=${3:?the port}
    if ! ls /usr/lib/postgresql/*/bin/initdb >/dev/null 2>&1; then
        # Root installs it; another user through sudo (a CI runner's usual setup).
        sudo=()
        [ "$(id -u)" = 0 ] || sudo=(sudo)
        "${sudo[@]}" apt-get update -qq
        "${sudo[@]}" env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq postgresql >/dev/null
    fi
    bin=$(bindir)
    mkdir -p "$dir"
    [ "$(id -u)" = 0 ] && chown postgres: "$dir"
    as_postgres "$bin/initdb" -D "$dir/data" -U postgres --auth=trust -E UTF8 >/dev/null
    # The socket in the cluster's directory, not /var/run/postgresql (which may not exist).
    as_postgres "$bin/pg_ctl" -D "$dir/data" -l "$dir/log" -w \
        -o "-c listen_addresses=127.0.0.1 -p $port -k $dir -c max_connections=300" start >/dev/null
    echo "postgres://postgres@127.0.0.1:$port/postgres"
    ;;
stop)
    bin=$(bindir)
    as_postgres "$bin/pg_ctl" -D "$dir/data" -m fast -w stop >/dev/null
    ;;
*)
    echo "usage: $0 start DIR PORT | stop DIR" >&2
    exit 2
    ;;
esac
