#!/usr/bin/env bash
# Regenerates screenshots/: the whole workbench window on the live loop in Phase I (object 01)
# and in a Phase II scene (B, place 2), and each side panel, rendered headless on wgpu (Mesa's
# lavapipe here) by the `screenshots` test of app/tests/gui_live.rs. Also prints the window's
# redraw rate with the camera orbiting. Needs mesa-vulkan-drivers (see tools/test.sh).
#
# Usage: tools/screenshots.sh [output folder, default screenshots]
set -euo pipefail

cd "$(dirname "$0")/.."
out_dir=$(realpath -m "${1:-screenshots}")
mkdir -p "$out_dir"
export WGPU_BACKEND=vulkan
if [ -f /usr/share/vulkan/icd.d/lvp_icd.x86_64.json ]; then
  export VK_ICD_FILENAMES=/usr/share/vulkan/icd.d/lvp_icd.x86_64.json
fi
if [ -z "${XDG_RUNTIME_DIR:-}" ] || [ ! -d "${XDG_RUNTIME_DIR}" ]; then
  XDG_RUNTIME_DIR="$(mktemp -d)"; chmod 700 "$XDG_RUNTIME_DIR"; export XDG_RUNTIME_DIR
fi
DORSAL_SCREENSHOTS="$out_dir" cargo test -p dorsal --test gui_live screenshots -- --exact --nocapture
echo "screenshots in $out_dir"
