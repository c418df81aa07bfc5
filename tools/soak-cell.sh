#!/usr/bin/env bash
# Soak with everything on, the way a handover cell runs: the real handover recording
# (tests/data/handover/view1.mp4, a person's hands in 70 of its 77 frames) replayed as a 30 fps
# live camera, the palm detector and hand landmarks (tracked), the tracker and solver, H.264
# frames to a Rerun .rrd, an MCAP recording, ROS 2 over Zenoh to a router (a Python eclipse-zenoh
# session in router mode that also counts every sample), the TCP results stream to two clients
# that check the frames come in order, and results JSONL — for SECONDS, then the process is killed
# with SIGKILL (no clean shutdown) and the MCAP and the .rrd are read back.
#   tools/soak-cell.sh [SECONDS=3600] [OUT=/tmp/deskrange-soak-cell]
# DESKRANGE_BIN: a deskrange binary to use instead of building the release one; Pythons as for the
# tests (DESKRANGE_ZENOH_PYTHON: eclipse-zenoh; DESKRANGE_MCAP_PYTHON: mcap + mcap-ros2-support;
# default: .ci/run's venvs); DESKRANGE_RERUN: Rerun's own CLI (`pip install rerun-sdk==0.36.3`),
# whose `rerun rrd verify` and `rerun rrd stats` read the .rrd back.
set -euo pipefail
cd "$(dirname "$0")/.."
seconds="${1:-3600}"
out="${2:-/tmp/deskrange-soak-cell}"
py_zenoh="${DESKRANGE_ZENOH_PYTHON:-$HOME/.cache/deskrange/py/zenoh/bin/python}"
py_mcap="${DESKRANGE_MCAP_PYTHON:-$HOME/.cache/deskrange/py/mcap/bin/python}"
rerun="${DESKRANGE_RERUN:-$HOME/.cache/deskrange/py/rerun/bin/rerun}"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/deskrange/target}"
if [ -z "${DESKRANGE_BIN:-}" ]; then
  cargo build --release --no-default-features --features cli --bin deskrange
  DESKRANGE_BIN="$CARGO_TARGET_DIR/release/deskrange"
fi
bin="$DESKRANGE_BIN"
rm -rf "$out"; mkdir -p "$out"
data=tests/data/handover
# View 1's profile: its calibration, the table found from the cup standing on it.
"$bin" eval multiview --calibration $data/calibration.json --boxes1 $data/boxes1.jsonl \
  --boxes2 $data/boxes2.jsonl --mono 1 --out "$out/eval" >"$out/eval.log" 2>&1
profile="$out/eval/view1-profile.toml"
free_port() { python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])'; }
zport=$(free_port); tport=$(free_port)
pids=()
cleanup() { for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done; }
trap cleanup EXIT
"$py_zenoh" tools/soak_peers.py router "tcp/127.0.0.1:$zport" "$out/router.jsonl" >"$out/router.log" 2>&1 &
pids+=($!)
for _ in $(seq 100); do grep -q ready "$out/router.log" && break; sleep 0.1; done
grep -q ready "$out/router.log" || { cat "$out/router.log"; exit 1; }
every=$(( seconds >= 600 ? 60 : 10 ))
# --seconds beyond the soak: the run is still going when it is killed.
"$bin" live --replay $data/view1.mp4 --replay-fps 30 --profile "$profile" --backend palm \
  --rerun "save=$out/soak.rrd" --rerun-images h264 \
  --mcap "$out/soak.mcap" --cell soak --zenoh-connect "tcp/127.0.0.1:$zport" \
  --serve-tcp "$tport" --output "$out/results.jsonl" \
  --seconds $(( seconds * 2 )) --report-every "$every" 2>"$out/soak.log" &
live=$!
pids+=($live)
for c in 1 2; do
  python3 tools/soak_peers.py tcp "127.0.0.1:$tport" "$out/tcp$c.jsonl" >"$out/tcp$c.log" 2>&1 &
  pids+=($!)
done
sleep "$seconds"
kill -9 "$live"
wait "$live" 2>/dev/null || true
sleep 2
cleanup
sleep 3
ls -l "$out"
# A live .rrd has no footer (docs/robustness.md); after SIGKILL its last message may be cut.
"$rerun" rrd verify --check-footers false "$out/soak.rrd" >"$out/rrd.txt" 2>&1 && echo "rrd verify: ok" \
  || { echo "rrd verify: FAILED"; tail -5 "$out/rrd.txt"; }
"$rerun" rrd stats "$out/soak.rrd" >>"$out/rrd.txt" 2>&1 || true
tail -20 "$out/rrd.txt"
"$py_mcap" - "$out/soak.mcap" <<'PY' | tee "$out/mcap.txt"
# The MCAP as a reader that shares no code with the writer sees it after SIGKILL: no footer, so it
# is streamed record by record up to the last complete one.
import sys
from mcap.stream_reader import StreamReader
from mcap.records import Channel, Message
topics, counts, last_ns, backwards, error = {}, {}, {}, 0, None
with open(sys.argv[1], "rb") as f:
    try:
        for record in StreamReader(f, emit_chunks=False).records:
            if isinstance(record, Channel):
                topics[record.id] = record.topic
            elif isinstance(record, Message):
                t = topics.get(record.channel_id, "?")
                counts[t] = counts.get(t, 0) + 1
                if record.log_time < last_ns.get(t, 0):
                    backwards += 1
                last_ns[t] = record.log_time
    except Exception as e:  # the unfinished tail
        error = f"{type(e).__name__}: {e}"
for t in sorted(counts):
    print(f"mcap {t}: {counts[t]} messages")
print(f"mcap messages out of time order: {backwards}; reading stopped at: {error or 'the end'}")
PY
python3 - "$out" "$seconds" <<'PY'
import json, os, sys
out, seconds = sys.argv[1], float(sys.argv[2])
rows = []
for line in open(os.path.join(out, "soak.log")):
    if line.startswith("report "):
        rows.append(dict(kv.split("=", 1) for kv in line.split()[1:]))
if len(rows) < 3:
    sys.exit("too few reports")
print("| t (s) | fps | source dropped | latency mean / p95 (ms) | RSS (MiB) | Rerun logged / dropped |")
print("|---:|---:|---:|---:|---:|---:|")
for r in rows:
    print(f"| {r['t_s']} | {r['fps']} | {r['source_dropped']} | {r['latency_ms']} / {r['latency_p95_ms']} | {r['rss_mib']} | {r['rerun_logged']} / {r['rerun_dropped']} |")
warm = [r for r in rows if float(r["t_s"]) >= min(300.0, seconds / 6)]
rss = [float(r["rss_mib"]) for r in warm]
growth = 100.0 * (rss[-1] - rss[0]) / rss[0]
stuck = [r["t_s"] for r in rows if float(r["fps"]) == 0.0]
last = rows[-1]
print(f"RSS after warm-up (t = {warm[0]['t_s']} s) {rss[0]:.1f} MiB, at the end {rss[-1]:.1f} MiB, "
      f"max {max(rss):.1f} MiB: growth {growth:+.2f} %")
print(f"source frames {last['source_frames']}, processed {last['processed']}, dropped {last['source_dropped']}")
print("intervals with no frame processed:", stuck or "none")
ok = growth <= 5.0 and not stuck
for c in (1, 2):
    end = [json.loads(l) for l in open(os.path.join(out, f"tcp{c}.jsonl"))][-1]
    print(f"TCP client {c}: {end}")
    ok = ok and end.get("out_of_order", 1) == 0 and end.get("lines", 0) > 0
router = [json.loads(l) for l in open(os.path.join(out, "router.jsonl"))]
print(f"Zenoh router: {router[-1]}")
print("PASS" if ok else "FAIL")
sys.exit(0 if ok else 1)
PY
