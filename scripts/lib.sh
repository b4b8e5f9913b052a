# Helpers shared by the scripts that run local services (slurm-local.sh, tracking-server.sh).
# Source it after setting SCRIPT_NAME (the prefix of error messages):
#   SCRIPT_NAME=slurm-local; source "$PROJECT_DIR/scripts/lib.sh"

die() { echo "$SCRIPT_NAME: $*" >&2; exit 1; }

free_port() {  # a TCP port free on 127.0.0.1 now
    python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'
}

alive() { [[ -f "$1" ]] && kill -0 "$(head -n 1 "$1")" 2>/dev/null; }  # alive PID_FILE
