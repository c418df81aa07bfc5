#!/usr/bin/env bash
# Soak: the live pipeline for an hour — the demo's synthetic frames replayed as a 30 fps live
# source (decoded once, delivered on the source's clock, newest frame only), the workspace
# detector, the tracker, the solver, results JSONL out, and the Rerun log (JPEG frames, boxes, 3D
# points, trajectories) to an .rrd file — with a status line every minute. At the end it prints
# memory after warm-up against the end, the fps range, and whether any minute processed nothing.
#   tools/soak.sh [SECONDS=3600] [OUT=/tmp/deskrange-soak]
# KEEP_RRD=1 keeps the .rrd (about 2.5 GB per hour of 1280×800 frames).
set -euo pipefail
cd "$(dirname "$0")/.."
seconds="${1:-3600}"
out="${2:-/tmp/deskrange-soak}"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/deskrange/target}"
cargo build --release --no-default-features --features cli --bin deskrange
bin="$CARGO_TARGET_DIR/release/deskrange"
mkdir -p "$out"
every=$(( seconds >= 600 ? 60 : 10 ))
"$bin" live --replay assets/demo --replay-fps 30 \
  --profile assets/demo/profile.toml \
  --backend workspace --background assets/demo/background/empty.png --no-hands \
  --rerun "save=$out/soak.rrd" --output "$out/results.jsonl" \
  --seconds "$seconds" --report-every "$every" 2> >(tee "$out/soak.log" >&2)
sleep 1
ls -l "$out/soak.rrd" "$out/results.jsonl" | tee -a "$out/soak.log"
python3 - "$out/soak.log" "$seconds" <<'PY'
import re, sys
rows = []
for line in open(sys.argv[1]):
    if line.startswith("report "):
        rows.append(dict(kv.split("=", 1) for kv in line.split()[1:]))
if len(rows) < 3:
    sys.exit("too few reports")
seconds = float(sys.argv[2])
warm = [r for r in rows if float(r["t_s"]) >= min(300.0, seconds / 6)]
rss = [float(r["rss_mib"]) for r in warm]
fps = [float(r["fps"]) for r in rows[1:]]
stuck = [r["t_s"] for r in rows if float(r["fps"]) == 0.0]
growth = 100.0 * (rss[-1] - rss[0]) / rss[0]
print(f"reports: {len(rows)}; RSS after warm-up (t = {warm[0]['t_s']} s) {rss[0]:.1f} MiB, "
      f"at the end {rss[-1]:.1f} MiB, max {max(rss):.1f} MiB: growth {growth:+.2f} %")
print(f"fps per interval: min {min(fps):.2f}, max {max(fps):.2f}, mean {sum(fps)/len(fps):.2f}")
last = rows[-1]
print(f"source frames {last['source_frames']}, processed {last['processed']}, source drops "
      f"{last['source_dropped']}, Rerun logged {last['rerun_logged']} / dropped {last['rerun_dropped']}, "
      f"mean decode→results latency (last interval) {last['latency_ms']} ms")
print("intervals with no frame processed:", stuck or "none")
ok = growth < 5.0 and not stuck
print("PASS" if ok else "FAIL")
sys.exit(0 if ok else 1)
PY
[ "${KEEP_RRD:-0}" = 1 ] || rm -f "$out/soak.rrd"
