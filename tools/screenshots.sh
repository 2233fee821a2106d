#!/usr/bin/env bash
# Runs the viewport demo in a virtual X server (Xvfb, Mesa lavapipe) and saves a picture of the
# screen to screenshots/demo.png. Needs: xvfb xauth x11-utils xdotool imagemagick
# mesa-vulkan-drivers (see shared/reference/rust-stack.md).
#
# Usage: tools/screenshots.sh [extra viewport_demo arguments, e.g. --points 100000]
set -euo pipefail

cd "$(dirname "$0")/.."
out_dir=screenshots
mkdir -p "$out_dir"
# The first free display from 99 up (other X servers may be running).
display_num=${DISPLAY_NUM:-99}
while [[ -e "/tmp/.X11-unix/X$display_num" || -e "/tmp/.X$display_num-lock" ]]; do
    display_num=$((display_num + 1))
done
# Seconds to wait for the window, then for the first frames (lavapipe compiles shaders first).
window_timeout_s=${WINDOW_TIMEOUT_S:-60}
settle_s=${SETTLE_S:-4}

cargo build -p dorsal --example viewport_demo
target_dir=${CARGO_TARGET_DIR:-target}
demo="$target_dir/debug/examples/viewport_demo"

runtime_dir=$(mktemp -d)
chmod 700 "$runtime_dir"
Xvfb ":$display_num" -screen 0 1280x800x24 -nolisten tcp &
xvfb_pid=$!
demo_pid=""
cleanup() {
    if [[ -n "$demo_pid" ]]; then kill "$demo_pid" 2>/dev/null || true; fi
    kill "$xvfb_pid" 2>/dev/null || true
    rm -rf "$runtime_dir"
}
trap cleanup EXIT

export DISPLAY=":$display_num" XDG_RUNTIME_DIR="$runtime_dir"
for _ in $(seq 20); do
    if xdpyinfo >/dev/null 2>&1; then break; fi
    sleep 0.5
done
xdpyinfo >/dev/null 2>&1 || { echo "Xvfb did not start on :$display_num" >&2; exit 1; }
export WGPU_BACKEND=vulkan VK_ICD_FILENAMES=/usr/share/vulkan/icd.d/lvp_icd.x86_64.json
# No portal or D-Bus session here: keep accesskit from waiting for one.
export NO_AT_BRIDGE=1
"$demo" "$@" &
demo_pid=$!

for _ in $(seq "$window_timeout_s"); do
    if xdotool search --name '^Dorsal$' >/dev/null 2>&1; then break; fi
    if ! kill -0 "$demo_pid" 2>/dev/null; then echo "the demo exited early" >&2; exit 1; fi
    sleep 1
done
xdotool search --name '^Dorsal$' >/dev/null || { echo "no Dorsal window after ${window_timeout_s}s" >&2; exit 1; }
sleep "$settle_s"
import -window root "$out_dir/demo.png"
echo "wrote $out_dir/demo.png"
