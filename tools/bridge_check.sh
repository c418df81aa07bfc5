#!/usr/bin/env bash
# ROS 2 over DDS through a real zenoh-bridge-ros2dds: `deskrange live --zenoh-keys ros2dds` joins
# the bridge (which listens as a Zenoh router), the bridge puts the topics on DDS, and an
# independent DDS subscriber (tools/dds_sub.py: Cyclone DDS's Python binding, announcing itself
# as a ROS 2 node) receives /deskrange/detections and compares every message with deskrange's
# results. All on loopback (unicast discovery, no multicast needed).
#
#   BRIDGE=/path/to/zenoh-bridge-ros2dds DDS_PYTHON=/path/to/venv/bin/python \
#     tools/bridge_check.sh [BIN] [FRAMES]
#
# BRIDGE: a zenoh-bridge-ros2dds built for Zenoh 1.10 (the bridge is not built by this
# repository: see docs/robots.md). DDS_PYTHON: a Python with `cyclonedds==11.0.1`. BIN: a built
# deskrange (default target/debug/deskrange).
set -euo pipefail
cd "$(dirname "$0")/.."
BIN="${1:-${CARGO_TARGET_DIR:-target}/debug/deskrange}"
FRAMES="${2:-60}"
: "${BRIDGE:?set BRIDGE to a zenoh-bridge-ros2dds binary}" "${DDS_PYTHON:?set DDS_PYTHON}"
OUT="$(mktemp -d)"
PORT=$("$DDS_PYTHON" -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')
export CYCLONEDDS_URI='<CycloneDDS><Domain id="any"><General><Interfaces><NetworkInterface name="lo"/></Interfaces><AllowMulticast>false</AllowMulticast></General><Discovery><ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>20</MaxAutoParticipantIndex><Peers><Peer address="127.0.0.1"/></Peers></Discovery></Domain></CycloneDDS>'
ROS_DISTRO=jazzy "$BRIDGE" -l "tcp/127.0.0.1:$PORT" --no-multicast-scouting > "$OUT/bridge.log" 2>&1 &
bridge=$!
trap 'kill $bridge 2>/dev/null || true' EXIT
"$DDS_PYTHON" tools/dds_sub.py deskrange "$FRAMES" 120 --compare "$OUT/results.jsonl" > "$OUT/dds.jsonl" &
sub=$!
sleep 3
"$BIN" live --replay assets/demo --replay-fps 10 --frames "$FRAMES" \
  --profile assets/demo/profile.toml --backend workspace \
  --background assets/demo/background/empty.png --no-hands \
  --zenoh-connect "tcp/127.0.0.1:$PORT" --zenoh-keys ros2dds --output "$OUT/results.jsonl" \
  2> "$OUT/live.log"
wait $sub
grep -h "Route Subscriber (Zenoh:deskrange/detections" "$OUT/bridge.log" | sed 's/\x1b\[[0-9;]*m//g' | head -3
tail -n 1 "$OUT/dds.jsonl"
