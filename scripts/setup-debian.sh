#!/usr/bin/env bash
# Installs the Debian 12 packages beadmill needs (as root, or through sudo when run as a user).
#   scripts/setup-debian.sh           build tools only (the engine, `run`, `check`, `bench`, tests)
#   scripts/setup-debian.sh --render  also what the headless renderer, the window, video and
#                                     the recording tests need: Vulkan on the CPU (lavapipe),
#                                     X11 client libraries and Xvfb, ffmpeg, and the rerun SDK
#                                     for Python in ~/.cache/beadmill-venv (reads .rrd files back)
set -euo pipefail
packages=(build-essential ca-certificates curl librsvg2-bin)   # librsvg2-bin: the PNG of `beadmill sweep`
if [ "${1:-}" = "--render" ]; then
  packages+=(
    libvulkan1 mesa-vulkan-drivers                                        # offscreen rendering on the CPU (lavapipe)
    xvfb xauth libx11-6 libx11-xcb1 libxcursor1 libxi6 libxkbcommon-x11-0 # a window, also under Xvfb
    ffmpeg                                                                # MP4 video, ffprobe
    python3 python3-venv                                                  # the rerun SDK for the recording tests
  )
fi
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  as_root=()
  [ "$(id -u)" -eq 0 ] || as_root=(sudo)
  "${as_root[@]}" apt-get update
  "${as_root[@]}" env DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends "${missing[@]}"
fi
if [ "${1:-}" = "--render" ]; then
  venv="${BEADMILL_VENV:-$HOME/.cache/beadmill-venv}"
  if ! "$venv/bin/python" -c "import rerun, rerun.experimental" >/dev/null 2>&1; then
    python3 -m venv "$venv"
    "$venv/bin/pip" install --quiet "rerun-sdk[datafusion]==0.36.3" ||
      echo "warning: could not install the rerun SDK for Python into $venv; the tests that read recordings back will say so" >&2
  fi
fi
if ! command -v cargo >/dev/null 2>&1; then
  echo "cargo not found: install Rust 1.85 or newer (https://rustup.rs), then rerun" >&2
  exit 1
fi
# The test command ends with the lint: clippy comes with rustup's default profile; a minimal
# one lacks it.
if ! cargo clippy --version >/dev/null 2>&1; then
  if command -v rustup >/dev/null 2>&1; then
    rustup component add clippy
  else
    echo "cargo clippy not found: install it with your Rust (rustup component add clippy)" >&2
    exit 1
  fi
fi
echo "ready: $(cargo --version)"
