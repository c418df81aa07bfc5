#!/usr/bin/env bash
# Three deskrange cells (three processes, each its own Zenoh session) publish through one Zenoh
# router (a session in router mode, as rmw_zenohd is) to one independent Python subscriber
# (eclipse-zenoh + rosbags), which must get every frame of every cell in order, empty arrays
# included, with the positions the cells sent; then a late subscriber must still get the
# latched /tf_static and camera_info from the publishers' caches.
#
# Usage: tools/three_cells.sh [FRAMES] [PERIOD_MS]     (from the scratch crate's root)
set -euo pipefail
cd "$(dirname "$0")/.."
FRAMES=${1:-200}
PERIOD_MS=${2:-10}
PY=/root/.cache/deskrange/py/zenoh/bin/python
BIN=target/debug/examples
OUT=$(mktemp -d)
PORT=$($PY -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')
EP=tcp/127.0.0.1:$PORT
pids=()
cleanup() { for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done; }
trap cleanup EXIT

$BIN/zenoh_router "$EP" > "$OUT/router.log" 2>&1 &
pids+=($!)
for _ in $(seq 100); do grep -q ready "$OUT/router.log" && break; sleep 0.1; done

$PY tools/zenoh_sub.py --connect "$EP" --cell a --cell b --cell c --frames "$FRAMES" \
    --timeout 120 > "$OUT/sub.jsonl" 2> "$OUT/sub.err" &
sub=$!
pids+=($sub)
for _ in $(seq 100); do grep -q ready "$OUT/sub.jsonl" 2>/dev/null && break; sleep 0.1; done

cells=()
for j in 0 1 2; do
    name=$(echo a b c | cut -d' ' -f$((j + 1)))
    $BIN/cell_pub --cell "$name" --index $j --connect "$EP" --frames "$FRAMES" \
        --period-ms "$PERIOD_MS" 2> "$OUT/cell_$name.log" &
    cells+=($!)
    pids+=($!)
done
# A late subscriber, started once every cell has sent 20 frames (so well after the latched
# messages, sent before frame 1), must still read them from the publishers' caches.
for _ in $(seq 600); do
    n=0
    for c in a b c; do
        [ "$(grep -c "\"cell\": \"$c\"" "$OUT/sub.jsonl" 2>/dev/null || true)" -ge 20 ] && n=$((n + 1))
    done
    [ $n -eq 3 ] && break
    sleep 0.05
done
$PY tools/zenoh_sub.py --connect "$EP" --late --timeout 2 > "$OUT/late.jsonl" 2> "$OUT/late.err" || true

status=0
wait "$sub" || status=$?
for p in "${cells[@]}"; do wait "$p" || status=$?; done
cat "$OUT"/cell_*.log
tail -n 1 "$OUT/sub.jsonl"
# Every position the subscriber decoded is the one the cell sent (cell_pub's formula).
$PY - "$OUT/sub.jsonl" "$FRAMES" <<'EOF' || status=1
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1]) if '"cell"' in l and '"seq"' in l]
frames = int(sys.argv[2])
bad, empty = 0, 0
for r in rows:
    j, k = "abc".index(r["cell"]), r["seq"] - 1
    want = [[0.5 + 0.001 * k, -0.2 + 0.05 * i, 0.1 * j] for i in range(k % 3)]
    got = [d["position"] for d in r["detections"]]
    empty += not got
    if len(got) != len(want) or any(abs(a - b) > 1e-12 for g, w in zip(got, want) for a, b in zip(g, w)):
        bad += 1
    if [d["id"] for d in r["detections"]] != [str(i) for i in range(k % 3)]:
        bad += 1
    if r["frame_id"] != "deskrange_world":
        bad += 1
lat = sorted((r["source_timestamp_ns"] - r["stamp_ns"]) / 1e6 for r in rows)
recv = sorted((r["receive_ns"] - r["source_timestamp_ns"]) / 1e3 for r in rows)
q = lambda v, f: round(v[round((len(v) - 1) * f)], 1) if v else None
print(json.dumps({"messages": len(rows), "expected": 3 * frames, "empty_arrays": empty,
                  "position_mismatches": bad,
                  "stamp_to_publish_ms_p50": q(lat, 0.5),
                  "publish_to_python_receive_us": {"p50": q(recv, 0.5), "p95": q(recv, 0.95),
                                                   "max": q(recv, 1.0)}}))
sys.exit(0 if bad == 0 and len(rows) == 3 * frames else 1)
EOF
echo "late subscriber:"
grep -E 'tf_static|camera_info' "$OUT/late.jsonl" | cut -c1-200 || { echo "no latched message"; status=1; }
n_latched=$(grep -cE '"(tf_static|camera_info)"' "$OUT/late.jsonl" || true)
echo "latched messages from the caches: $n_latched (want 6: 3 camera_info + 3 tf_static)"
[ "$n_latched" -ge 6 ] || status=1
grep liveliness "$OUT/sub.jsonl" | $PY -c 'import json,sys; [print(k) for k in json.loads(sys.stdin.readline())["liveliness"]]'
echo "logs in $OUT; status $status"
exit $status
