#!/usr/bin/env bash
# Check that DDS traffic of a command stays on this machine.
#
# Usage: tools/check_dds_local.sh [--seconds N] [COMMAND [ARG...]]
#
# Reads the TX packet counters of every non-loopback interface, runs COMMAND (default: a tiny
# rclpy talker and listener, two processes) with the project's Fast DDS profile,
# ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and a random ROS_DOMAIN_ID, samples the UDP/TCP sockets
# of those processes and their children with `ss -tuanp` while they run, ends them by PID
# (SIGINT, then SIGKILL), and prints the counters before and after.
#
# Exit status: 0 if the TX packet count of every non-loopback interface did not move and no
# socket of those processes LISTENS on an RTPS port (7400 + 250 d + ...) of a non-loopback
# address; 1 otherwise; 2 on a usage or start-up error. With STRICT=1 any non-loopback socket fails.
#
# Why not "no non-loopback socket at all": with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST,
# rmw_fastrtps (Jazzy) appends an unspecified-address locator to the metatraffic unicast list,
# and Fast DDS 2.14 then opens one send socket on 0.0.0.0 and one on the external address per
# participant, on ephemeral ports, whatever the XML profile says. Every RTPS listening port stays
# on 127.0.0.1 and the external TX counter does not move; STRICT=1 shows those two sockets.
#
# Environment: ROS_DOMAIN_ID (default random 1..100), FASTDDS_DEFAULT_PROFILES_FILE (default
# config/fastdds_localhost.xml), DDS_CHECK_DISCOVERY_RANGE (default LOCALHOST), PYTHON (default
# .venv/bin/python). FASTRTPS_DEFAULT_PROFILES_FILE passes through unchanged: Jazzy's Fast DDS 2.14
# reads only that name; FASTDDS_DEFAULT_PROFILES_FILE is the Fast DDS 3.x name.
set -u

REPO=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
PYTHON=${PYTHON:-$REPO/.venv/bin/python}
SECONDS_TO_RUN=5

if [[ ${1:-} == --seconds ]]; then
  SECONDS_TO_RUN=${2:?--seconds needs a value}
  shift 2
fi

export FASTDDS_DEFAULT_PROFILES_FILE=${FASTDDS_DEFAULT_PROFILES_FILE:-$REPO/config/fastdds_localhost.xml}
export FASTRTPS_DEFAULT_PROFILES_FILE=${FASTRTPS_DEFAULT_PROFILES_FILE:-$FASTDDS_DEFAULT_PROFILES_FILE}
export ROS_AUTOMATIC_DISCOVERY_RANGE=${DDS_CHECK_DISCOVERY_RANGE:-LOCALHOST}
export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-$((1 + RANDOM % 100))}
export RMW_IMPLEMENTATION=${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}
export PYTHONUNBUFFERED=1

if [[ ! -f $FASTDDS_DEFAULT_PROFILES_FILE ]]; then
  echo "profile $FASTDDS_DEFAULT_PROFILES_FILE not found" >&2
  exit 2
fi

WORK=$(mktemp -d)
PIDS=()

# True while PID runs (a zombie, exited but not yet reaped, does not count).
running() {
  local state
  state=$(awk '{print $3}' /proc/"$1"/stat 2>/dev/null) || return 1
  [[ -n $state && $state != Z ]]
}

cleanup() {
  # End every process started here and its descendants, each by PID: SIGINT, then SIGKILL after 5 s.
  ((${#PIDS[@]})) || return 0
  local -a all
  local pid alive
  mapfile -t all < <(descendants "${PIDS[@]}")
  for pid in "${all[@]}"; do
    kill -INT "$pid" 2>/dev/null
  done
  for _ in $(seq 50); do
    alive=0
    for pid in "${all[@]}"; do
      running "$pid" && alive=1
    done
    ((alive)) || break
    sleep 0.1
  done
  for pid in "${all[@]}"; do
    kill -KILL "$pid" 2>/dev/null
  done
  for pid in "${PIDS[@]}"; do
    wait "$pid" 2>/dev/null
  done
  PIDS=()
}
trap 'cleanup; rm -rf "$WORK"' EXIT

tx_counts() {
  local dev name
  for dev in /sys/class/net/*; do
    name=${dev##*/}
    [[ $name == lo ]] && continue
    printf '%s %s\n' "$name" "$(cat "$dev/statistics/tx_packets" 2>/dev/null || echo '?')"
  done
}

# The PIDs given and all their descendants, one per line.
descendants() {
  local -a todo=("$@")
  local pid child
  while ((${#todo[@]})); do
    pid=${todo[0]}
    todo=("${todo[@]:1}")
    echo "$pid"
    for child in $(cat /proc/"$pid"/task/*/children 2>/dev/null); do
      todo+=("$child")
    done
  done
}

sample_sockets() {
  local pid
  for pid in $(descendants "${PIDS[@]}"); do
    ss -tuanpH 2>/dev/null | grep -E "pid=$pid," || true
  done
}

TALKER=$(cat <<'EOF'
import rclpy
from rclpy.executors import ExternalShutdownException
from std_msgs.msg import String

# Jazzy's rclpy (7.1) has no `with rclpy.init():` (init returns None), hence try/finally.
rclpy.init()
count = [0]
try:
    node = rclpy.create_node('dds_check_talker')
    pub = node.create_publisher(String, 'dds_check', 10)

    def tick():
        count[0] += 1
        pub.publish(String(data=f'hello {count[0]}'))

    node.create_timer(0.1, tick)
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
finally:
    rclpy.try_shutdown()
print(f'talker: published {count[0]}', flush=True)
EOF
)

LISTENER=$(cat <<'EOF'
import rclpy
from rclpy.executors import ExternalShutdownException
from std_msgs.msg import String

rclpy.init()
got = [0]
try:
    node = rclpy.create_node('dds_check_listener')
    node.create_subscription(String, 'dds_check', lambda msg: got.__setitem__(0, got[0] + 1), 10)
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
finally:
    rclpy.try_shutdown()
print(f'listener: received {got[0]}', flush=True)
EOF
)

echo "FASTDDS_DEFAULT_PROFILES_FILE=$FASTDDS_DEFAULT_PROFILES_FILE"
echo "FASTRTPS_DEFAULT_PROFILES_FILE=${FASTRTPS_DEFAULT_PROFILES_FILE:-(unset; Fast DDS 2.x reads only this one)}"
echo "ROS_DOMAIN_ID=$ROS_DOMAIN_ID ROS_AUTOMATIC_DISCOVERY_RANGE=$ROS_AUTOMATIC_DISCOVERY_RANGE RMW_IMPLEMENTATION=$RMW_IMPLEMENTATION"
tx_counts >"$WORK/tx_before"

if (($#)); then
  echo "command: $*"
  "$@" >"$WORK/cmd.log" 2>&1 &
  PIDS+=($!)
else
  echo "command: rclpy talker + listener on topic dds_check for ${SECONDS_TO_RUN} s"
  if [[ ! -x $PYTHON ]]; then
    echo "$PYTHON not found; run make venv or set PYTHON" >&2
    exit 2
  fi
  "$PYTHON" -c "$LISTENER" >"$WORK/listener.log" 2>&1 &
  PIDS+=($!)
  "$PYTHON" -c "$TALKER" >"$WORK/talker.log" 2>&1 &
  PIDS+=($!)
fi
echo "pids: ${PIDS[*]}"

# Sample several times: participants open more sockets as discovery proceeds.
: >"$WORK/sockets"
steps=$((SECONDS_TO_RUN * 2))
for ((i = 0; i < steps; i++)); do
  sleep 0.5
  sample_sockets >>"$WORK/sockets"
done
early=()
for pid in "${PIDS[@]}"; do
  running "$pid" || early+=("$pid")
done
cleanup
tx_counts >"$WORK/tx_after"

echo
echo "TX packets on non-loopback interfaces (before -> after, delta):"
join "$WORK/tx_before" "$WORK/tx_after" | while read -r name before after; do
  if [[ $before =~ ^[0-9]+$ && $after =~ ^[0-9]+$ ]]; then
    delta=$((after - before))
  else
    delta='?'
  fi
  printf '  %-12s %12s -> %12s  (%s)\n' "$name" "$before" "$after" "$delta"
done

echo
echo "sockets of those processes (ss -tuanp, union of samples):"
sed -E 's/[[:space:]]+/ /g; s/ $//' "$WORK/sockets" | sort -u | sed 's/^/  /' >"$WORK/sockets_unique"
if [[ -s $WORK/sockets_unique ]]; then
  cat "$WORK/sockets_unique"
else
  echo "  (none seen)"
fi

for log in "$WORK"/*.log; do
  [[ -e $log ]] || continue
  echo
  echo "output of ${log##*/}:"
  tail -n 20 "$log" | sed 's/^/  /'
done

# Local address is column 5 of `ss -tuanpH`: Netid State Recv-Q Send-Q Local:Port Peer:Port Process.
bad=$(awk '{
  local = $5
  sub(/:[^:]*$/, "", local)          # drop the port
  gsub(/^\[|\]$/, "", local)          # [::1] -> ::1
  sub(/%.*$/, "", local)              # drop an interface scope (127.0.0.1%lo)
  if (local ~ /^127\./ || local == "::1" || local ~ /^::ffff:127\./) next
  print
}' "$WORK/sockets_unique")

echo
status=0
if ((${#early[@]})) && ((! $#)); then
  echo "ERROR: process(es) ${early[*]} exited before the end of the run; the check saw too little"
  status=2
fi
if ((! $#)) && ! grep -qE 'listener: received [1-9]' "$WORK/listener.log"; then
  echo "ERROR: the listener received nothing, so the profile does not let the two processes talk"
  status=2
fi
moved=$(join "$WORK/tx_before" "$WORK/tx_after" | awk '$2 ~ /^[0-9]+$/ && $3 ~ /^[0-9]+$/ && $3 != $2 {print $1}')
# RTPS well-known ports of this domain: PB = 7400 + 250 d; multicast PB, PB+1; unicast PB+10+2i, PB+11+2i.
listening_bad=$(printf '%s\n' "$bad" | awk -v d="$ROS_DOMAIN_ID" 'NF {
  port = $5; sub(/^.*:/, "", port); port += 0
  pb = 7400 + 250 * d
  if (port == pb || port == pb + 1 || (port >= pb + 10 && port < pb + 250)) print
}')
if [[ -n $moved ]]; then
  echo "FAIL: TX packets moved on: $moved"
  exit 1
fi
if [[ -n $listening_bad ]]; then
  echo "FAIL: RTPS ports bound to a non-loopback or wildcard address:"
  echo "$listening_bad"
  exit 1
fi
if [[ -n $bad ]]; then
  echo "send-only sockets on non-loopback addresses (ephemeral ports; see the header of this script):"
  echo "$bad"
  if [[ ${STRICT:-0} == 1 ]]; then
    echo "FAIL (STRICT=1)"
    exit 1
  fi
fi
((status)) && exit "$status"
if [[ ! -s $WORK/sockets_unique ]]; then
  echo "PASS (no UDP/TCP sockets at all: shared memory only, or the command opened none)"
else
  echo "PASS: external TX did not move, and every RTPS port of those processes is on loopback"
fi
exit 0
