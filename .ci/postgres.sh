#!/usr/bin/env bash
# Start a throwaway PostgreSQL server for the tuning tests (RDBStorage across worker processes).
#
# Run as root: installs Debian's postgresql package if missing, creates (once) a cluster
# "gh_harvest" listening on 127.0.0.1 only, starts it if it is down, and creates (once) a
# database. Safe to run again while the server is up, and while tests use it.
# stdout is one line for the caller:
#   eval "$(.ci/postgres.sh)"   # exports GH_HARVEST_POSTGRES_URL
set -euo pipefail

PORT="${GH_HARVEST_POSTGRES_PORT:-55432}"
CLUSTER=gh_harvest
ROLE=gh_harvest
PASSWORD=gh_harvest
DATABASE=gh_harvest_test

log() { echo "postgres.sh: $*" >&2; }

if [ "$(id -u)" -ne 0 ]; then
    log "run me as root (I install postgresql and act as the postgres user)"
    exit 1
fi
if ! command -v pg_createcluster >/dev/null 2>&1; then
    log "installing postgresql (apt-get)"
    apt-get update -qq >&2
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq postgresql >&2
fi

VERSION="$(ls /usr/lib/postgresql | sort -V | tail -n 1)"
if ! pg_lsclusters --no-header | awk '{print $2}' | grep -qx "$CLUSTER"; then
    log "creating cluster $VERSION/$CLUSTER on 127.0.0.1:$PORT"
    pg_createcluster "$VERSION" "$CLUSTER" --port "$PORT" >&2
    # Local tests only: no outside connections; durability is not needed for a throwaway database.
    printf "listen_addresses = '127.0.0.1'\nmax_connections = 200\nfsync = off\n" \
        > "/etc/postgresql/$VERSION/$CLUSTER/conf.d/gh_harvest.conf"
fi
if ! pg_lsclusters --no-header | awk -v c="$CLUSTER" '$2 == c {print $4}' | grep -qx online; then
    log "starting cluster $VERSION/$CLUSTER"
    pg_ctlcluster "$VERSION" "$CLUSTER" start >&2
fi
PORT="$(pg_lsclusters --no-header | awk -v c="$CLUSTER" '$2 == c {print $3}')"

psql_admin() { su postgres -c "psql --quiet --no-psqlrc -p $PORT -v ON_ERROR_STOP=1 $*" >&2; }
for _ in $(seq 50); do
    su postgres -c "pg_isready -q -h 127.0.0.1 -p $PORT" && break
    sleep 0.2
done
psql_admin "-c \"DO \\\$\\\$ BEGIN IF NOT EXISTS (SELECT FROM pg_roles WHERE rolname = '$ROLE') THEN
    CREATE ROLE $ROLE LOGIN PASSWORD '$PASSWORD'; END IF; END \\\$\\\$;\""
# Created once and kept: dropping it on every run would cut off a test run still using it. Tests
# need no empty database (each names its studies uniquely).
if ! su postgres -c "psql --no-psqlrc -p $PORT -tAc \"SELECT 1 FROM pg_database WHERE datname = '$DATABASE'\"" | grep -qx 1; then
    psql_admin "-c 'CREATE DATABASE $DATABASE OWNER $ROLE'"
fi

URL="postgresql://$ROLE:$PASSWORD@127.0.0.1:$PORT/$DATABASE"
log "ready: $URL"
echo "export GH_HARVEST_POSTGRES_URL=$URL"
