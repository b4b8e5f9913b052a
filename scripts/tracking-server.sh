#!/usr/bin/env bash
# The shared tracking server: `mlflow server` over a PostgreSQL backend store, with MLflow's
# artefact proxy and basic-auth app, on 127.0.0.1 only.
#
#   scripts/tracking-server.sh up       # PostgreSQL (initialised on first use) + mlflow server
#   scripts/tracking-server.sh down     # stops both, by their PIDs
#   scripts/tracking-server.sh status
#
# Credentials of the server's admin user come from MLFLOW_TRACKING_USERNAME and
# MLFLOW_TRACKING_PASSWORD, else from MLflow's own credentials file ~/.mlflow/credentials
# (mlflow_tracking_username = …, mlflow_tracking_password = …): never from a file in the repo.
# The same variables or file let clients (jobs, the report, the UI's users) log in. The first
# `up` makes that user the server's admin.
#
# State, all under $SERVER_DIR (default: .server/ of the project, git-ignored):
#   postgres/  the database cluster, owned by an unprivileged user ($SERVER_PG_USER, default
#              postgres; created if missing: root cannot run PostgreSQL), its password in pg.pass
#   artifacts/ the artefacts the server proxies (--serve-artifacts)
#   auth.ini, auth.db, flask.key  the basic-auth app's config (generated, mode 600), its user
#              store and its CSRF key
#   *.pid, log/
# Ports: SERVER_PORT (default 5001), SERVER_PG_PORT (default: a free port, kept in pg.port).
# SERVER_AUTH_CACHE_S (default 60): how long a worker trusts a user/password it has checked
# instead of checking the scrypt hash again, MLflow's auth_cache_ttl_seconds (0: every request,
# MLflow's default). A password change or a deleted user may take that long to reach every worker.
set -euo pipefail

PROJECT_DIR="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
DIR="${SERVER_DIR:-$PROJECT_DIR/.server}"
PORT="${SERVER_PORT:-5001}"
PG_USER="${SERVER_PG_USER:-postgres}"
PYTHON="${PYTHON:-$PROJECT_DIR/.venv/bin/python}"
PG_DATA="$DIR/postgres"

SCRIPT_NAME=tracking-server
# shellcheck source=scripts/lib.sh
source "$PROJECT_DIR/scripts/lib.sh"  # die, free_port, running, alive

pg_bin() {
    local bin
    bin="$(ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -V | tail -n 1)"
    [[ -n "$bin" ]] || bin="$(dirname "$(command -v pg_ctl 2>/dev/null || echo /nonexistent/x)")"
    [[ -x "$bin/pg_ctl" ]] || die "PostgreSQL not found: apt-get install postgresql"
    echo "$bin"
}

as_pg() {  # run a command as the database's unprivileged owner
    if [[ "$(id -u)" == 0 ]]; then
        runuser -u "$PG_USER" -- "$@"
    else
        "$@"
    fi
}

credential() {  # credential username|password: from the environment, else ~/.mlflow/credentials
    local name="$1" variable value
    variable="MLFLOW_TRACKING_${name^^}"
    value="${!variable:-}"
    if [[ -z "$value" && -f "$HOME/.mlflow/credentials" ]]; then
        value="$(sed -n "s/^[[:space:]]*mlflow_tracking_${name}[[:space:]]*=[[:space:]]*//p" \
            "$HOME/.mlflow/credentials" | tail -n 1)"
    fi
    [[ -n "$value" ]] || die "no $variable: set it (and MLFLOW_TRACKING_$([[ $name == username ]] && echo PASSWORD || echo USERNAME)), or write ~/.mlflow/credentials"
    echo "$value"
}

check_password() {  # the rules MLflow's basic-auth app applies to its admin, checked before anything starts
    local password source
    password="$(credential password)"
    source="MLFLOW_TRACKING_PASSWORD"
    [[ -n "${MLFLOW_TRACKING_PASSWORD:-}" ]] || source="mlflow_tracking_password in ~/.mlflow/credentials"
    (( ${#password} >= 12 )) ||
        die "$source: the server's admin password must have at least 12 characters (MLflow's rule), it has ${#password}"
    [[ "$password" != password1234 ]] ||
        die "$source: password1234, the default of older MLflow versions, is refused by MLflow's server; choose another"
}

stop_pid() {  # stop_pid TARGET NAME: SIGTERM, then SIGKILL after 30 s (TARGET: PID, or -PGID)
    local target="$1" name="$2"
    running "$target" || return 0
    kill -TERM -- "$target"
    for _ in $(seq 150); do running "$target" || return 0; sleep 0.2; done
    echo "tracking-server: $name ($target) did not stop on SIGTERM, killing it" >&2
    kill -KILL -- "$target" 2>/dev/null || true
}

start_postgres() {
    local bin pg_port
    bin="$(pg_bin)"
    if [[ "$(id -u)" == 0 ]] && ! id "$PG_USER" >/dev/null 2>&1; then
        useradd --system --no-create-home --shell /usr/sbin/nologin "$PG_USER"
    fi
    mkdir -p "$DIR/log"
    chmod 755 "$DIR"
    if [[ ! -f "$PG_DATA/PG_VERSION" ]]; then
        mkdir -p "$PG_DATA"
        [[ "$(id -u)" == 0 ]] && chown "$PG_USER" "$PG_DATA"
        chmod 700 "$PG_DATA"
        as_pg test -w "$PG_DATA" || die "$PG_USER cannot write $PG_DATA (every parent directory must be searchable by it): set SERVER_DIR"
        umask 077
        "$PYTHON" -c 'import secrets; print(secrets.token_urlsafe(24))' >"$DIR/pg.pass"
        cp "$DIR/pg.pass" "$DIR/pg.pass.initdb"
        [[ "$(id -u)" == 0 ]] && chown "$PG_USER" "$DIR/pg.pass.initdb"
        as_pg "$bin/initdb" -D "$PG_DATA" -U mlflow --auth=scram-sha-256 \
            --pwfile="$DIR/pg.pass.initdb" -E UTF8 >"$DIR/log/initdb.log"
        rm -f "$DIR/pg.pass.initdb"
        umask 022
        free_port >"$DIR/pg.port"
    fi
    pg_port="${SERVER_PG_PORT:-$(cat "$DIR/pg.port")}"
    echo "$pg_port" >"$DIR/pg.port"
    if ! alive "$PG_DATA/postmaster.pid"; then
        touch "$DIR/log/postgres.log"
        [[ "$(id -u)" == 0 ]] && chown "$PG_USER" "$DIR/log/postgres.log"
        as_pg "$bin/pg_ctl" -D "$PG_DATA" -l "$DIR/log/postgres.log" -w -t 60 start \
            -o "-c listen_addresses=127.0.0.1 -p $pg_port -k $PG_DATA" >/dev/null
    fi
    # the database of the tracking store, once
    export PGPASSWORD
    PGPASSWORD="$(cat "$DIR/pg.pass")"
    if ! "$bin/psql" -h 127.0.0.1 -p "$pg_port" -U mlflow -d postgres -tAc \
        "SELECT 1 FROM pg_database WHERE datname = 'mlflow'" | grep -q 1; then
        "$bin/createdb" -h 127.0.0.1 -p "$pg_port" -U mlflow mlflow
    fi
}

backend_uri() {
    echo "postgresql+psycopg2://mlflow:$(cat "$DIR/pg.pass")@127.0.0.1:$(cat "$DIR/pg.port")/mlflow"
}

start_mlflow() {
    local user password
    user="$(credential username)"
    password="$(credential password)"
    mkdir -p "$DIR/artifacts" "$DIR/log"
    (
        umask 077
        cat >"$DIR/auth.ini" <<EOF
[mlflow]
default_permission = READ
database_uri = sqlite:///$DIR/auth.db
admin_username = $user
admin_password = $password
authorization_function = mlflow.server.auth:authenticate_request_basic_auth
auth_cache_ttl_seconds = ${SERVER_AUTH_CACHE_S:-60}
EOF
    )
    if [[ ! -s "$DIR/flask.key" ]]; then  # the auth app's CSRF key, the same across restarts
        (umask 077; "$PYTHON" -c 'import secrets; print(secrets.token_hex(32))' >"$DIR/flask.key")
    fi
    # Its own process group (setsid): `down` stops the server and the uvicorn workers it starts by
    # that group's id, the PID in mlflow.pid. The store's password travels in the environment, not on the command line (ps).
    MLFLOW_AUTH_CONFIG_PATH="$DIR/auth.ini" MLFLOW_BACKEND_STORE_URI="$(backend_uri)" \
        MLFLOW_FLASK_SERVER_SECRET_KEY="$(cat "$DIR/flask.key")" \
        MLFLOW_SERVER_ENABLE_JOB_EXECUTION=false \
        nohup setsid "$PYTHON" -m mlflow server --app-name basic-auth \
        --host 127.0.0.1 --port "$PORT" --workers "${SERVER_WORKERS:-2}" \
        --serve-artifacts --artifacts-destination "$DIR/artifacts" \
        >"$DIR/log/mlflow.log" 2>&1 </dev/null &
    echo $! >"$DIR/mlflow.pid"
    echo "$PORT" >"$DIR/mlflow.port"
    for _ in $(seq 300); do
        # /health once the port takes connections (bash's /dev/tcp: no interpreter to start
        # five times a second beside the starting server)
        if (: <>"/dev/tcp/127.0.0.1/$PORT") 2>/dev/null &&
            python3 -c "import urllib.request; urllib.request.urlopen('http://127.0.0.1:$PORT/health', timeout=1)" 2>/dev/null; then
            return 0
        fi
        [[ -f "$DIR/auth.db" ]] && chmod 600 "$DIR/auth.db"  # the users' password hashes
        alive "$DIR/mlflow.pid" || { tail -n 30 "$DIR/log/mlflow.log" >&2; die "mlflow server exited (log above)"; }
        sleep 0.2
    done
    tail -n 30 "$DIR/log/mlflow.log" >&2
    die "mlflow server did not answer on /health within 60 s"
}

up() {
    alive "$DIR/mlflow.pid" || check_password
    start_postgres
    if alive "$DIR/mlflow.pid"; then
        echo "tracking-server: mlflow server already up (PID $(cat "$DIR/mlflow.pid"))"
    else
        start_mlflow
    fi
    echo "tracking-server: up on http://127.0.0.1:$PORT (PostgreSQL on 127.0.0.1:$(cat "$DIR/pg.port"), artefacts in $DIR/artifacts)"
    echo "export MLFLOW_TRACKING_URI=http://127.0.0.1:$PORT"
}

down() {
    if [[ -f "$DIR/mlflow.pid" ]]; then
        stop_pid "-$(cat "$DIR/mlflow.pid")" "mlflow server and its workers"
        rm -f "$DIR/mlflow.pid"
    fi
    if [[ -f "$PG_DATA/postmaster.pid" ]]; then
        stop_pid "$(head -n 1 "$PG_DATA/postmaster.pid")" postgres
    fi
    echo "tracking-server: down"
}

status() {
    [[ -f "$DIR/mlflow.port" ]] && PORT="$(cat "$DIR/mlflow.port")"
    alive "$DIR/mlflow.pid" && echo "mlflow server: PID $(cat "$DIR/mlflow.pid"), http://127.0.0.1:$PORT" || echo "mlflow server: down"
    alive "$PG_DATA/postmaster.pid" && echo "postgres: PID $(head -n 1 "$PG_DATA/postmaster.pid"), port $(cat "$DIR/pg.port")" || echo "postgres: down"
}

case "${1:-}" in
    up) up ;;
    down) down ;;
    status) status ;;
    *) die "usage: $0 up|down|status" ;;
esac
