# Helpers shared by the scripts that run local services (slurm-local.sh, tracking-server.sh).
# Source it after setting SCRIPT_NAME (the prefix of error messages):
#   SCRIPT_NAME=slurm-local; source "$PROJECT_DIR/scripts/lib.sh"

die() { echo "$SCRIPT_NAME: $*" >&2; exit 1; }

free_port() {  # a TCP port free on 127.0.0.1 now
    python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'
}

# A process that has exited stays in the process table, a zombie, until its parent reaps it; a
# daemon's parent is init, which may take seconds to. Such a process has stopped: `kill -0` alone
# would wait for the reaping.
running() {  # running PID|-PGID: the process, or a process of the group, has not exited
    local target="$1" file stat state pgrp
    if [[ ! -d /proc/self ]]; then kill -0 -- "$target" 2>/dev/null; return; fi
    if [[ "$target" != -* ]]; then
        read -r stat 2>/dev/null <"/proc/$target/stat" || return 1
        [[ "${stat##*) }" != Z* ]]
        return
    fi
    for file in /proc/[0-9]*/stat; do
        read -r stat 2>/dev/null <"$file" || continue
        read -r state _ pgrp _ <<<"${stat##*) }"
        [[ "$pgrp" == "${target#-}" && "$state" != Z ]] && return 0
    done
    return 1
}

alive() { [[ -f "$1" ]] && running "$(head -n 1 "$1")"; }  # alive PID_FILE
