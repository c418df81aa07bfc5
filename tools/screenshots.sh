#!/usr/bin/env bash
# The README's screenshots, as a user sees them: docs/rerun-demo.png (the Rerun viewer on the demo
# with deskrange's blueprint) and docs/app-demo.png (the app on its embedded demo), both under Xvfb
# with software Vulkan (Mesa lavapipe). Run from the repository root:
#
#   tools/screenshots.sh [BIN]        # BIN: a built deskrange (default: target/debug/deskrange)
#
# Needs: xvfb, mesa-vulkan-drivers, libvulkan1, xdotool, pngquant (apt); the rerun-sdk 0.36.3
# viewer and pillow in a venv ($S/venv, made here if missing).
#
# The viewer's Vulkan swapchain never reaches an Xvfb screen (a root grab is black), so its
# screenshot is asked of the running viewer over gRPC (rerun.experimental.ViewerClient) once
# playback has stopped at the end; the viewer opens at 2x, hence the 3200x2000 screen. The app's own
# rendering does show on Xvfb, so a root grab works there.
set -euo pipefail
BIN="${1:-${CARGO_TARGET_DIR:-target}/debug/deskrange}"
S="${S:-/tmp/deskrange-shots}"
mkdir -p "$S/xdg" && chmod 700 "$S/xdg"
if ! "$S/venv/bin/python" -c "import rerun, PIL" 2>/dev/null; then
  python3 -m venv "$S/venv"
  "$S/venv/bin/pip" install -q rerun-sdk==0.36.3 pillow
fi
# 1. The recording.
"$BIN" detect --images assets/demo/ --backend workspace --no-hands \
  --background assets/demo/background/empty.png --profile assets/demo/profile.toml \
  --frame-rate 10 --output "$S/dets.jsonl" --rerun save="$S/demo.rrd"
# 2. The viewer.
cat > "$S/shot.py" <<'PY'
import sys
from rerun.experimental import ViewerClient
ViewerClient.connect().save_screenshot(sys.argv[1])
PY
xvfb-run -a -s "-screen 0 3200x2000x24" bash -c "
  XDG_RUNTIME_DIR=$S/xdg WGPU_BACKEND=vulkan $S/venv/bin/rerun $S/demo.rrd --window-size 1600x1000 & pid=\$!
  sleep 5; xdotool mousemove 1400 24          # the pointer on the empty top bar: no tooltip
  sleep 145; $S/venv/bin/python $S/shot.py $S/rerun.png; sleep 30; kill \$pid"
"$S/venv/bin/python" -c "from PIL import Image; Image.open('$S/rerun.png').convert('RGB').resize((1600, 1000), Image.LANCZOS).save('$S/rerun_1600.png')"
pngquant --quality 80-98 --speed 1 --strip -f -o docs/rerun-demo.png "$S/rerun_1600.png"
# 3. The app.
T="$(mktemp -d)"; chmod 700 "$T"
xvfb-run -a -s "-screen 0 1600x1000x24" bash -c "
  XDG_CONFIG_HOME=$T XDG_DATA_HOME=$T XDG_RUNTIME_DIR=$T $BIN gui --window-size 1600x1000 & pid=\$!
  sleep 45; $S/venv/bin/python -c 'from PIL import ImageGrab; ImageGrab.grab().convert(\"RGB\").save(\"docs/app-demo.png\", optimize=True)'
  kill \$pid"
echo "wrote docs/rerun-demo.png and docs/app-demo.png"
