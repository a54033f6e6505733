#!/usr/bin/env bash
# MAVProxy against the SITL vehicle: connect, download and list the parameters, arm
# (COMMAND_ACK ACCEPTED and the heartbeat's armed flag), disarm. A manual check, not in CI.
#
#   tests/python/check_mavproxy.sh [udp|tcp]        (default: udp)
#
#   udp  the vehicle runs with --gcs udpout:127.0.0.1:PORT; MAVProxy --master=udpin:127.0.0.1:PORT
#   tcp  MAVProxy --master=tcp:127.0.0.1:5760 (the vehicle's TCP server, instance 0)
#
# Env: AUTOPILOT_BIN (default target/release/autopilot), SPEED (default 2),
#      KEEP=1 keeps the work folder (MAVProxy's output and tlog, the vehicle's stderr).
# Needs .venv-gcs (tests/python/gcs_tools.sh, run here first). Exit 0 when every check passes.
set -euo pipefail
cd "$(dirname "$0")/../.."
REPO="$PWD"
LINK="${1:-udp}"
SPEED="${SPEED:-2}"
tests/python/gcs_tools.sh
PY="$REPO/.venv-gcs/bin/python"
W="$(mktemp -d /tmp/check-mavproxy.XXXXXX)"

VEHICLE_PID=""
cleanup() {
  exec 3>&- 2>/dev/null || true            # closing the hold fifo stops the vehicle (SIGINT)
  if [ -n "$VEHICLE_PID" ]; then wait "$VEHICLE_PID" 2>/dev/null || true; fi
  if [ "${KEEP:-0}" = 1 ]; then echo "work folder kept: $W"; else rm -rf "$W"; fi
}
trap cleanup EXIT

case "$LINK" in
  udp)
    PORT="$("$PY" -c 'import sys; sys.path.insert(0, "tests/python"); import sitl_process; print(sitl_process.free_udp_port())')"
    MASTER="udpin:127.0.0.1:$PORT"
    ;;
  tcp)
    PORT="-"
    MASTER="tcp:127.0.0.1:5760"
    ;;
  *) echo "usage: $0 [udp|tcp]" >&2; exit 2 ;;
esac

# The vehicle lives while fd 3 (the fifo's writer) is open; sitl_process.py stops it on EOF.
mkfifo "$W/hold"
"$PY" tests/python/sitl_process.py "$PORT" "$SPEED" < "$W/hold" > "$W/vehicle.out" 2> "$W/vehicle.err" &
VEHICLE_PID=$!
exec 3> "$W/hold"
sleep 1

# MAVProxy reads commands from stdin (not with --non-interactive); the sleeps are wall
# time for the connection, the parameter download and the ACKs. The module list leaves
# out ftp, so parameters come by PARAM_REQUEST_LIST (with ftp loaded MAVProxy tries
# MAVLink FTP @PARAM/param.pck first and falls back only when that fails).
(
  sleep 6
  echo "param show LARS_*"
  echo "param show MIS_TAKEOFF_ALT"
  sleep 1
  echo "arm throttle"
  sleep 4
  echo "disarm"
  sleep 3
  echo "exit"
) | (cd "$W" && timeout 60 "$REPO/.venv-gcs/bin/mavproxy.py" --master="$MASTER" \
      --source-system=255 --state-basedir="$W" \
      --default-modules=link,param,arm,mode,cmdlong,misc,wp,log,signing) > "$W/mavproxy.out" 2>&1 || true

exec 3>&-
wait "$VEHICLE_PID" 2>/dev/null || true
VEHICLE_PID=""

fail=0
check() { # name, extended regex over MAVProxy's output
  if grep -Eq "$2" "$W/mavproxy.out"; then echo "PASS $1"; else echo "FAIL $1"; fail=1; fi
}
check "connect (heartbeat from 1:1)" 'Detected vehicle 1:1'
check "PX4 mode decoded in the prompt" '(POSCTL|LOITER|MISSION|TAKEOFF|LAND|RTL|OFFBOARD)> '
check "parameter download" 'Received [1-9][0-9]* parameters'
check "param show LARS_*" '^(.*> )?LARS_X_K1 +[0-9.]+'
check "param show MIS_TAKEOFF_ALT" '^(.*> )?MIS_TAKEOFF_ALT +[0-9.]+'
check "arm accepted (COMMAND_ACK)" 'Got COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED'
check "armed (heartbeat flag)" '(^|> )ARMED'
check "disarmed (heartbeat flag)" 'DISARMED'

echo "--- mavproxy output ($MASTER) ---"
cat "$W/mavproxy.out"
if [ "$fail" != 0 ]; then
  echo "--- vehicle ---"
  cat "$W/vehicle.out" "$W/vehicle.err"
  echo "check_mavproxy.sh: FAILED" >&2
  exit 1
fi
echo "check_mavproxy.sh: all checks passed"
