#!/usr/bin/env bash
# Screenshots of the editor with each example project, under Xvfb on the software adapter
# (lavapipe). Usage: docs/screenshots.sh [BINARY [PROJECT…]] (default target/debug/voxflow,
# every project) — writes docs/editor-*.png,
# 1280×800 quantised to 64 colours (well under 150 KB each).
set -euo pipefail
BIN=${1:-target/debug/voxflow}
shift || true
ONLY=("$@")
DISP=:97
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-/tmp/xdg-voxflow}
mkdir -p "$XDG_RUNTIME_DIR"
Xvfb $DISP -screen 0 1280x800x24 >/dev/null 2>&1 &
XVFB=$!
trap 'kill $XVFB 2>/dev/null || true' EXIT
sleep 2
shot() { # name, wait seconds, args...
  local name=$1 wait=$2; shift 2
  XDG_CONFIG_HOME=$(mktemp -d) DISPLAY=$DISP "$BIN" "$@" >/dev/null 2>&1 &
  local app=$!
  sleep "$wait"
  # Park the pointer in a corner so no hover tooltip covers the view.
  command -v xdotool >/dev/null && DISPLAY=$DISP xdotool mousemove 1 1 && sleep 1
  DISPLAY=$DISP import -window root "/tmp/voxflow-shot-$name.png"
  kill $app 2>/dev/null || true
  wait $app 2>/dev/null || true
  # 64 colours, fewer where that is still over 150 KB (volumes have smooth gradients).
  for colors in 64 48 32; do
    convert "/tmp/voxflow-shot-$name.png" -colors $colors -strip "docs/editor-$name.png"
    [ "$(stat -c %s "docs/editor-$name.png")" -le 153600 ] && break
  done
  ls -l "docs/editor-$name.png"
}
if [ ${#ONLY[@]} -eq 0 ]; then
  shot quickstart 25
  ONLY=(height_field isosurface mesh_export mri_slices mri_isosurface mri_filters mri_segment mri_surface_tools fmri_oblique volume mri_volume)
fi
for p in "${ONLY[@]}"; do
  if [ -f "projects/$p.ron" ]; then shot "$p" 40 open "projects/$p.ron"; fi
done
