#!/bin/sh
# Container entry point: `panel serve app` on 0.0.0.0, configured from the environment.
#
#   DFCN_PORT                    listening port inside the container (default 5006)
#   DFCN_ALLOW_WEBSOCKET_ORIGIN  comma-separated host[:port] list of the origins (as the browser
#                                sees them) allowed to open the app's websocket
#                                (default "localhost:$DFCN_PORT,127.0.0.1:$DFCN_PORT": local only)
#   DFCN_NUM_PROCS               number of server processes, 0 = one per CPU (default 1)
#
# Arguments given to the container are appended to the `panel serve` command line.
set -eu

fail() {
    echo "dfcn-serve: $*" >&2
    exit 64
}

port="${DFCN_PORT:-5006}"
procs="${DFCN_NUM_PROCS:-1}"
origins="${DFCN_ALLOW_WEBSOCKET_ORIGIN:-localhost:${port},127.0.0.1:${port}}"

case "$port" in
    '' | *[!0-9]*) fail "DFCN_PORT must be an integer in [1, 65535], got '$port'" ;;
esac
[ "$port" -ge 1 ] && [ "$port" -le 65535 ] ||
    fail "DFCN_PORT must be an integer in [1, 65535], got '$port'"
case "$procs" in
    '' | *[!0-9]*) fail "DFCN_NUM_PROCS must be an integer >= 0 (0 = one per CPU), got '$procs'" ;;
esac

# One --allow-websocket-origin per comma-separated entry, put in front of the extra arguments.
n_origins=0
old_ifs=$IFS
IFS=','
set -f  # no pathname expansion of the entries (a '*' wildcard is a valid Bokeh origin pattern)
for origin in $origins; do
    origin=$(printf '%s' "$origin" | tr -d '[:space:]')
    case "$origin" in
        '') continue ;;
        */*) fail "DFCN_ALLOW_WEBSOCKET_ORIGIN entries are host[:port] without scheme or path, got '$origin'" ;;
    esac
    set -- --allow-websocket-origin "$origin" "$@"
    n_origins=$((n_origins + 1))
done
IFS=$old_ifs
set +f
[ "$n_origins" -gt 0 ] ||
    fail "DFCN_ALLOW_WEBSOCKET_ORIGIN must list at least one host[:port], got '$origins'"

exec python -m panel serve app \
    --address 0.0.0.0 \
    --port "$port" \
    --num-procs "$procs" \
    --liveness \
    "$@"
