#!/usr/bin/env bash
# Start Debian's PostgreSQL cluster (no systemd needed) and make sure the test
# role exists. Prints only the SQLAlchemy URL the test suite uses on stdout;
# everything else goes to stderr.
set -euo pipefail
role=spinestudy
version=$(ls /usr/lib/postgresql | sort -V | tail -n 1)
if ! pg_lsclusters -h | grep -q .; then
    pg_createcluster "$version" main >&2
fi
read -r cluster_version cluster_name port status _ < <(pg_lsclusters -h | head -n 1)
if [ "$status" != "online" ]; then
    pg_ctlcluster "$cluster_version" "$cluster_name" start >&2
fi
psql_admin() { runuser -u postgres -- psql -p "$port" -qtAX "$@"; }
for _ in $(seq 1 30); do psql_admin -c 'select 1' >/dev/null 2>&1 && break; sleep 1; done
if [ "$(psql_admin -c "select 1 from pg_roles where rolname = '$role'")" != "1" ]; then
    psql_admin -c "create role $role login createdb password '$role'" >&2
fi
if [ "$(psql_admin -c "select 1 from pg_database where datname = '$role'")" != "1" ]; then
    psql_admin -c "create database $role owner $role" >&2
fi
echo "postgresql+psycopg://$role:$role@127.0.0.1:$port/$role"
