#!/bin/sh
# Container entry point: `panel serve app` on 0.0.0.0, configured from the environment.
#
#   DFCN_PORT                    listening port inside the container, 1-65535 (default 5006;
#                                leading zeros are dropped: 00080 is 80)
#   DFCN_ALLOW_WEBSOCKET_ORIGIN  comma-separated host[:port] list of the origins (as the browser
#                                sees them) allowed to open the app's websocket
#                                (default "localhost:$DFCN_PORT,127.0.0.1:$DFCN_PORT": local only)
#   DFCN_ALLOW_HOST              comma-separated host[:port] list the HTTP Host header must match
#                                (default: the websocket origins; blocks DNS rebinding)
#   DFCN_NUM_PROCS               number of server processes, 0 = one per CPU, at most 4 per CPU
#                                (default 1)
#   DFCN_MAX_SESSIONS            open pages per process, 0 = no limit (default 10; read by
#                                app/server.py, checked here too)
#
# Entries are trimmed; an entry with a space inside, a scheme or a path is refused. Every
# refusal names the variable and exits with status 64. Arguments given to the container are
# appended to the `panel serve` command line.
set -eu

fail() {
    echo "dfcn-serve: $*" >&2
    exit 64
}

# A decimal integer without leading zeros on stdout, or nothing if "$1" is not one (at most
# 9 digits, so the shell's arithmetic never overflows).
decimal() {
    case "$1" in
        '' | *[!0-9]*) return 0 ;;
    esac
    digits=$(printf '%s' "$1" | sed 's/^0*//')
    [ "${#digits}" -le 9 ] || return 0
    printf '%s' "${digits:-0}"
}

trim() {
    printf '%s' "$1" | sed 's/^[[:space:]]*//; s/[[:space:]]*$//'
}

cpus=$(nproc 2>/dev/null || getconf _NPROCESSORS_ONLN 2>/dev/null || echo 1)
max_procs=$((4 * cpus))

raw_port=$(trim "${DFCN_PORT:-5006}")
port=$(decimal "$raw_port")
[ -n "$port" ] && [ "$port" -ge 1 ] && [ "$port" -le 65535 ] ||
    fail "DFCN_PORT must be an integer in [1, 65535], got '${DFCN_PORT:-}'"

raw_procs=$(trim "${DFCN_NUM_PROCS:-1}")
procs=$(decimal "$raw_procs")
[ -n "$procs" ] && [ "$procs" -le "$max_procs" ] ||
    fail "DFCN_NUM_PROCS must be an integer >= 0 (0 = one per CPU) and at most $max_procs" \
         "(4 per CPU, $cpus CPUs), got '${DFCN_NUM_PROCS:-}'"

if [ -n "${DFCN_MAX_SESSIONS+set}" ]; then
    sessions=$(decimal "$(trim "$DFCN_MAX_SESSIONS")")
    [ -n "$sessions" ] && [ "$sessions" -le 100000 ] ||
        fail "DFCN_MAX_SESSIONS must be an integer in [0, 100000] (0 = no limit)," \
             "got '$DFCN_MAX_SESSIONS'"
    export DFCN_MAX_SESSIONS="$sessions"
fi

# check_list NAME VALUE: the comma-separated host[:port] entries of VALUE, trimmed, ports
# without leading zeros, one per line on stdout; refuses a malformed entry or an empty list.
check_list() {
    name=$1
    value=$2
    n=0
    old_ifs=$IFS
    IFS=','
    set -f  # no pathname expansion of the entries (a '*' wildcard is a valid Bokeh pattern)
    for entry in $value; do
        entry=$(trim "$entry")
        case "$entry" in
            '') continue ;;
            */* | *[[:space:]]*)
                fail "$name entries are host[:port] without scheme, path or spaces, got '$entry'" ;;
        esac
        host=${entry%:*}
        if [ "$host" != "$entry" ]; then
            entry_port=${entry##*:}
            case "$entry_port" in
                '*') ;;
                *)
                    p=$(decimal "$entry_port")
                    [ -n "$p" ] && [ "$p" -ge 1 ] && [ "$p" -le 65535 ] ||
                        fail "$name entry '$entry' has a port outside [1, 65535]"
                    entry="$host:$p" ;;
            esac
            [ -n "$host" ] || fail "$name entry '$entry' has no host"
        fi
        printf '%s\n' "$entry"
        n=$((n + 1))
    done
    set +f
    IFS=$old_ifs
    [ "$n" -gt 0 ] || fail "$name must list at least one host[:port], got '$value'"
}

origins=$(check_list DFCN_ALLOW_WEBSOCKET_ORIGIN \
    "${DFCN_ALLOW_WEBSOCKET_ORIGIN:-localhost:${port},127.0.0.1:${port}}")
if [ -n "${DFCN_ALLOW_HOST+set}" ]; then
    hosts=$(check_list DFCN_ALLOW_HOST "$DFCN_ALLOW_HOST")
    DFCN_ALLOW_HOST=$(printf '%s\n' "$hosts" | paste -sd, -)
    export DFCN_ALLOW_HOST
fi

# One --allow-websocket-origin per entry, in front of the extra arguments.
old_ifs=$IFS
IFS='
'
set -f
reversed=''
for origin in $origins; do
    reversed="$origin
$reversed"
done
for origin in $reversed; do
    set -- --allow-websocket-origin "$origin" "$@"
done
set +f
IFS=$old_ifs

exec python -m panel serve app \
    --address 0.0.0.0 \
    --port "$port" \
    --num-procs "$procs" \
    --liveness \
    "$@"
