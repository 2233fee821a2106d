#!/usr/bin/env bash
# Dorsal's test command: installs what the tests need on a fresh Debian 12 machine with Rust
# (headless GUI tests run on Mesa's lavapipe Vulkan driver), then builds, lints and tests the
# whole workspace. CI (`.ci/run`) calls exactly this.
set -euo pipefail
cd "$(dirname "$0")/.."

as_root() { if [ "$(id -u)" -eq 0 ]; then "$@"; else sudo "$@"; fi; }

# System packages for the headless GUI tests (software Vulkan, X libraries winit loads) and for
# building the trial runner's beep (ALSA headers, found with pkg-config).
packages=(mesa-vulkan-drivers libvulkan1 libegl1 libegl-mesa0 libgl1-mesa-dri libx11-6 libx11-xcb1
  libxcursor1 libxi6 libxrandr2 libxkbcommon0 libxkbcommon-x11-0 libwayland-client0 xvfb xauth
  libasound2-dev pkg-config)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ "${#missing[@]}" -gt 0 ]; then
  echo "== installing: ${missing[*]}"
  as_root apt-get update -qq
  as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi
rustup component list --installed 2>/dev/null | grep -q '^clippy' || rustup component add clippy

# Pin the GPU tests to lavapipe so pictures do not depend on the machine.
export WGPU_BACKEND=vulkan
if [ -f /usr/share/vulkan/icd.d/lvp_icd.x86_64.json ]; then
  export VK_ICD_FILENAMES=/usr/share/vulkan/icd.d/lvp_icd.x86_64.json
fi
export CARGO_TERM_COLOR=never
# A fresh clone (CI) gains nothing from incremental caches, and they double the debug build's
# size on disk: a CI run once failed with "No space left on device". Kept for local re-runs.
if [ ! -d target ] && [ -z "${CARGO_TARGET_DIR:-}" ] && [ -z "${CARGO_INCREMENTAL:-}" ]; then
  export CARGO_INCREMENTAL=0
fi
echo "== disk: $(df -h --output=avail . | tail -1 | tr -d ' ') free where the build goes"
# winit and wgpu want a private runtime directory; CI has none.
if [ -z "${XDG_RUNTIME_DIR:-}" ] || [ ! -d "${XDG_RUNTIME_DIR}" ]; then
  XDG_RUNTIME_DIR="$(mktemp -d)"; chmod 700 "$XDG_RUNTIME_DIR"; export XDG_RUNTIME_DIR
fi

# Property tests draw new cases for every commit but the same cases for the same commit: the
# seed comes from the commit hash, and a red run is reproduced by exporting the printed seed.
if [ -z "${PROPTEST_RNG_SEED:-}" ]; then
  head_hex=$(git rev-parse --short=15 HEAD 2>/dev/null || echo 1)
  PROPTEST_RNG_SEED=$((16#$head_hex))
fi
export PROPTEST_RNG_SEED
echo "== property tests seeded with PROPTEST_RNG_SEED=$PROPTEST_RNG_SEED"

echo "== build"
cargo build --workspace --all-targets --locked
echo "== live RealSense source type-checks without librealsense (docs-only bindings)"
cargo check -p dorsal-drivers -p dorsal --features dorsal-drivers/realsense-docs-only,dorsal/realsense-docs-only --locked
echo "== clippy"
cargo clippy --workspace --all-targets --locked -- -D warnings
echo "== tests"
cargo test --workspace --locked
