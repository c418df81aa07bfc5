#!/usr/bin/env bash
# CLI benchmark: `deskrange solve` on N detections (default 200 000) read from and written to files,
# JSON parsing and writing included. Builds the release binary, makes the input from the demo's
# detections (fresh frame numbers and track ids), times 5 runs and reports peak RSS.
#   tools/bench-solve.sh [N]
set -euo pipefail
cd "$(dirname "$0")/.."
n="${1:-200000}"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/deskrange/target}"
cargo build --release --quiet
bin="$CARGO_TARGET_DIR/release/deskrange"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
python3 - "$n" assets/demo/detections.jsonl > "$work/dets.jsonl" <<'PY'
import json, sys
n = int(sys.argv[1])
frames = [json.loads(l) for l in open(sys.argv[2]) if l.strip()]
count, frame, rep = 0, 0, 0
out = sys.stdout
while count < n:
    for f in frames:
        f = dict(f, frame=frame)
        f["detections"] = [dict(d, track_id=d["track_id"] + 4 * rep) for d in f["detections"]][: n - count]
        count += len(f["detections"])
        frame += 1
        out.write(json.dumps(f, separators=(",", ":")) + "\n")
        if count >= n:
            break
    rep += 1
PY
echo "input: $(wc -l < "$work/dets.jsonl") frame lines, $n detections, $(du -h "$work/dets.jsonl" | cut -f1)"
for i in 1 2 3 4 5; do
  start=$(date +%s.%N)
  "$bin" solve --profile assets/demo/profile.toml --detections "$work/dets.jsonl" --output "$work/out.jsonl" 2>/dev/null
  end=$(date +%s.%N)
  echo "run $i: $(echo "$end - $start" | bc) s"
done
if [ -x /usr/bin/time ]; then
  /usr/bin/time -f "peak RSS: %M KiB" "$bin" solve --profile assets/demo/profile.toml --detections "$work/dets.jsonl" --output "$work/out.jsonl" 2>&1 | grep -E "peak|solved"
fi
echo "output: $(wc -l < "$work/out.jsonl") result lines"
