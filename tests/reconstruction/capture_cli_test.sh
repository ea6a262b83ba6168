#!/usr/bin/env bash
# Command-line checks of the capture core (issue 3): capture with a saved calibration, and
# bad input of every kind named by the issue, each a clear error with a non-zero exit.
set -uo pipefail
facecast=$1
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
failures=0
check() {  # check "description" command...
  local what=$1; shift
  if "$@" >"$work/out.txt" 2>&1; then echo "ok   - $what"; else echo "FAIL - $what: $(cat "$work/out.txt")"; failures=$((failures + 1)); fi
}
expect_error() {  # expect_error "description" pattern command...
  local what=$1 pattern=$2; shift 2
  local output status
  output=$("$@" 2>&1); status=$?
  if [ "$status" -ne 0 ] && grep -qiE "$pattern" <<<"$output"; then
    echo "ok   - $what (exit $status)"
  else
    echo "FAIL - $what: exit $status, output: $output"; failures=$((failures + 1))
  fi
}

# A calibration of all three units from simulated charts (quarter-size images), then a
# capture that reconstructs with it instead of the simulator's exact cameras.
check "calibrate all units" "$facecast" calibrate --simulate "$work/all" --all-units --views 6 --scale 0.5 -o "$work/rig.cal"
cp "$work/out.txt" "$work/calibrate.txt"
check "calibration prints each unit's stereo RMS" test "$(grep -c 'stereo RMS' "$work/calibrate.txt")" -eq 3
check "three pairs saved" grep -q '^pairs 3$' "$work/rig.cal"
check "capture with --calibration" "$facecast" capture --source sphere --frames 1 --scale 0.5 --map 32 \
  --calibration "$work/rig.cal" --dump "$work/dump05" -o "$work/sphere.mkv"
check "the archive decodes" "$facecast" decode "$work/sphere.mkv" --out "$work/decoded" --format ply
check "a mesh came out" test -s "$work/decoded/frame_00000.ply"

# Bad input.
printf 'P5\n' > "$work/notapng.png"
: > "$work/empty.png"
check "calibrate one unit" "$facecast" calibrate --simulate "$work/charts" --views 4 -o "$work/one.cal"
expect_error "capture: calibration of one pair for three units" "1 calibrated pair" \
  "$facecast" capture --source sphere --frames 1 --scale 0.5 --map 32 --calibration "$work/one.cal" -o "$work/x.mkv"
expect_error "capture: calibration for another image size" "calibrated for" \
  "$facecast" capture --source sphere --frames 1 --scale 0.25 --map 32 --calibration "$work/rig.cal" -o "$work/x.mkv"
expect_error "capture: missing calibration file" "calib|open|read" \
  "$facecast" capture --source sphere --frames 1 --scale 0.25 --calibration "$work/none.cal" -o "$work/x.mkv"
printf 'pair\ngarbage\n' > "$work/bad.cal"
expect_error "capture: corrupt calibration file" "calib|pair|parse|read|invalid" \
  "$facecast" capture --source sphere --frames 1 --scale 0.25 --calibration "$work/bad.cal" -o "$work/x.mkv"
printf 'ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n' > "$work/nofaces.ply"
expect_error "capture: mesh with no faces" "no faces|no vertices" \
  "$facecast" capture --source "$work/nofaces.ply" --frames 1 --scale 0.25 --map 32 -o "$work/x.mkv"
expect_error "stereo: unreadable image" "png|read|decode|image" \
  "$facecast" stereo "$work/notapng.png" "$work/charts/left_0.png" --min-disp 1 --max-disp 32 -o "$work/d.pfm"
expect_error "stereo: empty image file" "png|read|empty|image" \
  "$facecast" stereo "$work/empty.png" "$work/charts/left_0.png" --min-disp 1 --max-disp 32 -o "$work/d.pfm"
cp "$work/charts/left.txt" "$work/blank_left.txt"
# A full-size image without a chessboard (the rig's IR view of a sphere) and a smaller one.
check "capture --dump at full size" "$facecast" capture --source sphere --frames 1 --map 32 --dump "$work/dump1" -o "$work/full.mkv"
cp "$work/dump1/unit1_left.png" "$work/blank.png"
cp "$work/dump05/unit1_left.png" "$work/small.png"
expect_error "stereo: mismatched sizes" "differ in size" \
  "$facecast" stereo "$work/charts/left_0.png" "$work/small.png" --min-disp 1 --max-disp 32 -o "$work/d.pfm"
sed -i "3s|.*|$work/blank.png|" "$work/blank_left.txt"
expect_error "calibrate: chessboard not found" "not found in left image 2" \
  "$facecast" calibrate --left "$work/blank_left.txt" --right "$work/charts/right.txt" -o "$work/c.cal"
# Left and right views paired in the wrong order: no consistent stereo geometry exists.
tac "$work/charts/right.txt" > "$work/shuffled_right.txt"
expect_error "calibrate: non-converging calibration" "did not converge|converge" \
  "$facecast" calibrate --left "$work/charts/left.txt" --right "$work/shuffled_right.txt" -o "$work/c.cal"
head -n 3 "$work/charts/right.txt" > "$work/short_right.txt"
expect_error "calibrate: lists of different lengths" "images, right list" \
  "$facecast" calibrate --left "$work/charts/left.txt" --right "$work/short_right.txt" -o "$work/c.cal"

echo "$failures failure(s)"
[ "$failures" -eq 0 ]
