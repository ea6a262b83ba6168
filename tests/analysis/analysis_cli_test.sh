#!/usr/bin/env bash
# CLI checks of facecast register|filter|align|transcode, capture --register and bench registration: a small synthesised archive goes through each
# command; bad input (missing file, truncated archive, one frame, no output) fails with exit 1/2.
set -u
FACECAST="$1"
WORK="$(mktemp -d)"
trap 'rm -rf "$WORK"' EXIT
fail() { echo "FAIL: $*"; exit 1; }
"$FACECAST" synth --frames 4 --map-size 64 --texture-size 128 -o "$WORK/seq" >/dev/null 2>&1 || fail synth
"$FACECAST" encode "$WORK/seq" -o "$WORK/in.mkv" >/dev/null 2>&1 || fail encode
"$FACECAST" register "$WORK/in.mkv" -o "$WORK/reg.mkv" --json > "$WORK/reg.json" || fail register
grep -q '"poses"' "$WORK/reg.json" || fail "register json"
"$FACECAST" filter "$WORK/reg.mkv" -o "$WORK/filt.mkv" >/dev/null || fail filter
"$FACECAST" align "$WORK/filt.mkv" -o "$WORK/al.mkv" --flows "$WORK/flows" >/dev/null 2>&1 || fail align
[ -s "$WORK/flows/flow_00003.flo" ] || fail "flow file"
"$FACECAST" inspect "$WORK/al.mkv" >/dev/null 2>&1 || fail "aligned archive unreadable"
# transcode: the lossless archive re-coded lossy, rates and errors printed and the result readable.
"$FACECAST" transcode "$WORK/in.mkv" -o "$WORK/lossy.mkv" --bitrate 300k --json > "$WORK/tc.json" || fail transcode
grep -q '"total_kbps"' "$WORK/tc.json" && grep -q '"displacement_rms_mm"' "$WORK/tc.json" || fail "transcode json"
"$FACECAST" inspect "$WORK/lossy.mkv" >/dev/null 2>&1 || fail "transcoded archive unreadable"
# transcode --denoise: the registered archive denoised (DenoiseSequence) before lossy coding.
"$FACECAST" transcode "$WORK/reg.mkv" -o "$WORK/denoised.mkv" --bitrate 300k --denoise >/dev/null || fail "transcode --denoise"
"$FACECAST" inspect "$WORK/denoised.mkv" >/dev/null 2>&1 || fail "denoised archive unreadable"
"$FACECAST" transcode "$WORK/in.mkv" -o "$WORK/in.mkv" 2>/dev/null; [ $? -eq 1 ] || fail "transcode onto itself"
"$FACECAST" transcode "$WORK/in.mkv" -o "$WORK/x.mkv" --max-error -1 2>/dev/null; [ $? -eq 1 ] || fail "negative bound"
"$FACECAST" transcode "$WORK/missing.mkv" -o "$WORK/x.mkv" 2>/dev/null; [ $? -eq 1 ] || fail "transcode missing"
# capture --register: registration in the capture loop (small rig images and maps).
"$FACECAST" capture --source head --frames 3 --scale 0.5 --map 48 --register -o "$WORK/cap.mkv" > "$WORK/cap.log" 2>&1 \
  || { cat "$WORK/cap.log"; fail "capture --register"; }
grep -q "mean head-pose error" "$WORK/cap.log" || fail "capture --register pose report"
"$FACECAST" inspect "$WORK/cap.mkv" >/dev/null 2>&1 || fail "registered capture unreadable"
# bench registration: both methods on small maps, both the vectorised and the scalar search;
# JSON rows with the rates, errors and the speed-up over the k-d tree.
"$FACECAST" bench registration --size 64 --pairs 2 --repeat 1 --json > "$WORK/bench.json" || fail "bench registration"
grep -q '"speedup_vs_kdtree"' "$WORK/bench.json" && grep -q '"k-d tree ICP (FLANN)"' "$WORK/bench.json" \
  || fail "bench registration json"
"$FACECAST" bench registration --size 64 --pairs 2 --repeat 1 --methods map --scalar > "$WORK/bench.txt" \
  || fail "bench registration --scalar"
grep -q "displacement-map ICP" "$WORK/bench.txt" || fail "bench registration table"
"$FACECAST" bench registration --methods bogus 2>/dev/null; [ $? -ne 0 ] || fail "bench bad methods"
# Bad input.
"$FACECAST" register "$WORK/missing.mkv" -o "$WORK/x.mkv" 2>/dev/null; [ $? -eq 1 ] || fail "missing file"
head -c 3000 "$WORK/in.mkv" > "$WORK/cut.mkv"
"$FACECAST" filter "$WORK/cut.mkv" -o "$WORK/x.mkv" 2>/dev/null; [ $? -eq 1 ] || fail "truncated"
"$FACECAST" synth --frames 1 --map-size 64 --texture-size 128 -o "$WORK/one" >/dev/null 2>&1 || fail synth1
"$FACECAST" encode "$WORK/one" -o "$WORK/one.mkv" >/dev/null 2>&1 || fail encode1
"$FACECAST" align "$WORK/one.mkv" -o "$WORK/x.mkv" 2>/dev/null; [ $? -eq 1 ] || fail "one frame"
"$FACECAST" register "$WORK/in.mkv" 2>/dev/null; [ $? -ne 0 ] || fail "no output"
echo "analysis CLI checks passed"
