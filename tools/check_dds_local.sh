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
# Exit status: 0 if no socket of those processes is bound to a non-loopback address (a wildcard
# bind such as 0.0.0.0 or [::] counts as non-loopback: it receives from every interface),
# 1 if one is, 2 on a usage or start-up error.
#
# The TX deltas are informational: other processes on the machine also send packets. The socket
# check is the verdict.
set -u

REPO=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
PYTHON=${PYTHON:-$REPO/.venv/bin/python}
SECONDS_TO_RUN=5

if [[ ${1:-} == --seconds ]]; then
  SECONDS_TO_RUN=${2:?--seconds needs a value}
  shift 2
fi

export FASTDDS_DEFAULT_PROFILES_FILE=${FASTDDS_DEFAULT_PROFILES_FILE:-$REPO/config/fastdds_localhost.xml}
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-$((1 + RANDOM % 100))}
export RMW_IMPLEMENTATION=${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}
export PYTHONUNBUFFERED=1

if [[ ! -f $FASTDDS_DEFAULT_PROFILES_FILE ]]; then
  echo "profile $FASTDDS_DEFAULT_PROFILES_FILE not found" >&2
  exit 2
fi

WORK=$(mktemp -d)
PIDS=()

cleanup() {
  local pid
  for pid in "${PIDS[@]}"; do
    kill -INT "$pid" 2>/dev/null
  done
  for _ in $(seq 50); do
    local alive=0
    for pid in "${PIDS[@]}"; do
      kill -0 "$pid" 2>/dev/null && alive=1
    done
    ((alive)) || break
    sleep 0.1
  done
  for pid in "${PIDS[@]}"; do
    kill -KILL "$pid" 2>/dev/null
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

echo "profile: $FASTDDS_DEFAULT_PROFILES_FILE"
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
  kill -0 "$pid" 2>/dev/null || early+=("$pid")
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
sed -E 's/[[:space:]]+/ /g' "$WORK/sockets" | sort -u | sed 's/^/  /' >"$WORK/sockets_unique"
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
if [[ -n $bad ]]; then
  echo "FAIL: sockets bound to a non-loopback or wildcard address:"
  echo "$bad"
  exit 1
fi
((status)) && exit "$status"
if [[ ! -s $WORK/sockets_unique ]]; then
  echo "PASS (no UDP/TCP sockets at all: shared memory only, or the command opened none)"
else
  echo "PASS: every socket of those processes is bound to a loopback address"
fi
exit 0
