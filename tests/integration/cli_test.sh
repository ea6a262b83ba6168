#!/usr/bin/env bash
# End-to-end test of the facecast command line: demo, synth -> encode -> inspect -> decode,
# ffprobe on the archive, an interrupted (kill -9) encode, and bad input of several kinds.
set -uo pipefail
facecast=$1
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
failures=0
check() {  # check "description" command...
  local what=$1; shift
  if "$@"; then echo "ok   - $what"; else echo "FAIL - $what"; failures=$((failures + 1)); fi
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

# The main job, short.
check "demo runs" "$facecast" demo --out "$work/demo" --seconds 1 --map-size 64 --texture-size 128
check "demo wrote meshes" test -f "$work/demo/meshes/frame_00024.obj" -a -f "$work/demo/meshes/frame_00024.mtl" -a -f "$work/demo/meshes/frame_00024.png"
check "demo wrote sheet and report" test -s "$work/demo/sheet.png" -a -s "$work/demo/report.json"
check "demo report says bit-exact" grep -q '"bit_exact": true' "$work/demo/report.json"
check "demo also codes the low-rate profile" test -s "$work/demo/demo-low-rate.mkv"
check "demo reports the low-rate row" grep -q '"low_rate_kbit_per_s"' "$work/demo/report.json"

# synth -> encode -> inspect -> decode.
check "synth" "$facecast" synth --frames 12 -o "$work/seq" --map-size 64 --texture-size 128
check "encode" "$facecast" encode "$work/seq" -o "$work/a.mkv" --lossless --gop 4
check "inspect --json" bash -c "'$facecast' inspect '$work/a.mkv' --json | grep -q '\"frames\": 12'"
for format in ply obj drc; do
  check "decode --format $format" "$facecast" decode "$work/a.mkv" --out "$work/dec_$format" --format $format
done
check "decode is deterministic" bash -c "'$facecast' decode '$work/a.mkv' --out '$work/dec_again' >/dev/null && cmp '$work/dec_ply/frame_00005.ply' '$work/dec_again/frame_00005.ply'"
# Seeking: --start S [--duration D] writes the frames shown in [S, S + D), numbered as in a
# full decode and identical to it (12 frames, GOP 4: frame 5 is decoded from keyframe 4).
check "decode --start 0.2 --duration 0.16 gives frames 5..8" bash -c "'$facecast' decode '$work/a.mkv' --start 0.2 --duration 0.16 --out '$work/dec_seek' >/dev/null && [ \$(find '$work/dec_seek' -name 'frame_*.ply' | wc -l) -eq 4 ] && test -f '$work/dec_seek/frame_00005.ply' -a -f '$work/dec_seek/frame_00008.ply'"
check "seeked frames equal the full decode's" bash -c "cmp '$work/dec_ply/frame_00005.ply' '$work/dec_seek/frame_00005.ply' && cmp '$work/dec_ply/frame_00008.ply' '$work/dec_seek/frame_00008.ply'"
check "decode --start HH:MM:SS.s" bash -c "'$facecast' decode '$work/a.mkv' --start 00:00:00.4 --out '$work/dec_hms' >/dev/null && [ \$(find '$work/dec_hms' -name 'frame_*.ply' | wc -l) -eq 2 ]"
expect_error "decode --start past the end" "past the end.*last complete frame 11" "$facecast" decode "$work/a.mkv" --start 1 --out "$work/x"
expect_error "decode --start negative" "not a time" "$facecast" decode "$work/a.mkv" --start -1 --out "$work/x"
expect_error "decode --duration 0" "duration" "$facecast" decode "$work/a.mkv" --start 0.2 --duration 0 --out "$work/x"
check "decode --help explains --start" bash -c "'$facecast' decode --help | grep -q 'Cues'"
if command -v draco_decoder >/dev/null; then
  check "draco_decoder reads .drc" draco_decoder -i "$work/dec_drc/frame_00003.drc" -o "$work/check.ply"
fi
if command -v ffprobe >/dev/null; then
  check "ffprobe lists two video tracks" bash -c "[ \$(ffprobe -v error -select_streams v -show_entries stream=index -of csv=p=0 '$work/a.mkv' | wc -l) -eq 2 ]"
fi

# Lossy mode: the mask stays exact (demo exits non-zero otherwise); the bi-level mask rides on
# the texture blocks (2 video tracks), the H.264 mask of --mask-codec x264 is a third track.
check "lossy demo keeps the mask exact" "$facecast" demo --out "$work/lossy" --seconds 1 --map-size 64 --texture-size 128 --bitrate 300k
check "lossy demo reports lossy" grep -q '"lossless": false' "$work/lossy/report.json"
check "lossy encode with an error bound" "$facecast" encode "$work/seq" -o "$work/bound.mkv" --max-error 0.2
check "lossy archive decodes" "$facecast" decode "$work/bound.mkv" --out "$work/dec_bound"
check "inspect names the bi-level mask codec" bash -c "'$facecast' inspect '$work/bound.mkv' | grep -q '^mask codec    bilevel'"
check "lossy encode with the H.264 mask" "$facecast" encode "$work/seq" -o "$work/bound_x264.mkv" --max-error 0.2 --mask-codec x264
check "H.264-mask archive decodes" "$facecast" decode "$work/bound_x264.mkv" --out "$work/dec_bound_x264"
if command -v ffprobe >/dev/null; then
  check "bi-level-mask archive has two video tracks" bash -c "[ \$(ffprobe -v error -select_streams v -show_entries stream=index -of csv=p=0 '$work/bound.mkv' | wc -l) -eq 2 ]"
  check "H.264-mask archive has three video tracks" bash -c "[ \$(ffprobe -v error -select_streams v -show_entries stream=index -of csv=p=0 '$work/bound_x264.mkv' | wc -l) -eq 3 ]"
fi
check "lossy archive decodes from --start" bash -c "'$facecast' decode '$work/bound.mkv' --start 0.3 --out '$work/dec_bound_seek' >/dev/null && [ \$(find '$work/dec_bound_seek' -name 'frame_*.ply' | wc -l) -eq 5 ] && cmp '$work/dec_bound/frame_00009.ply' '$work/dec_bound_seek/frame_00009.ply'"
expect_error "bit rate below the floor" "below" "$facecast" encode "$work/seq" -o "$work/b.mkv" --bitrate 5k
expect_error "negative error bound" "positive" "$facecast" encode "$work/seq" -o "$work/b.mkv" --max-error -1
expect_error "unreachable error bound" "not reachable" "$facecast" encode "$work/seq" -o "$work/b.mkv" --max-error 0.001
expect_error "lossless contradicts bitrate" "contradicts" "$facecast" encode "$work/seq" -o "$work/b.mkv" --lossless --bitrate 300k
expect_error "lossy needs x264/x265" "lossy mode codes with" "$facecast" encode "$work/seq" -o "$work/b.mkv" --lossy --displacement-codec ffv1
expect_error "x264 has at most 10 bits" "at most 10 bits" "$facecast" encode "$work/seq" -o "$work/b.mkv" --lossy --displacement-bits 12
expect_error "lossy settings need lossy mode" "need --lossy" "$facecast" encode "$work/seq" -o "$work/b.mkv" --texture-crf 30
check "capture codes the low-rate stream directly" bash -c "'$facecast' capture --frames 2 --map 32 --scale 0.25 --bitrate 100k -o '$work/cap.mkv' | grep -q 'kbit/s: displacement'"
check "the lossy capture decodes" "$facecast" decode "$work/cap.mkv" --out "$work/dec_cap"
expect_error "malformed bit rate" "not a number" "$facecast" encode "$work/seq" -o "$work/b.mkv" --bitrate 3x

# Interrupted write: kill -9 an encode halfway; the file must read up to its last frame.
"$facecast" synth --frames 150 -o "$work/long" --map-size 64 --texture-size 128 >/dev/null
"$facecast" encode "$work/long" -o "$work/killed.mkv" --gop 10 >/dev/null 2>&1 &
pid=$!
for _ in $(seq 1 200); do
  size=$(stat -c %s "$work/killed.mkv" 2>/dev/null || echo 0)
  [ "$size" -gt 300000 ] && break
  sleep 0.02
done
kill -9 $pid 2>/dev/null; wait $pid 2>/dev/null
frames=$("$facecast" inspect "$work/killed.mkv" --json 2>/dev/null | sed -n 's/.*"frames": \([0-9]*\).*/\1/p')
check "killed archive readable (${frames:-0} frames)" test "${frames:-0}" -gt 0
check "killed archive decodes" "$facecast" decode "$work/killed.mkv" --out "$work/dec_killed"
# No Cues in a killed archive: --start falls back to a linear scan and gives the same frames.
half=$(( ${frames:-2} / 2 ))
start=$(awk "BEGIN { print $half / 25 }")
check "killed archive decodes from --start $start (no Cues)" bash -c "'$facecast' decode '$work/killed.mkv' --start $start --out '$work/dec_killed_seek' >/dev/null && [ \$(find '$work/dec_killed_seek' -name 'frame_*.ply' | wc -l) -eq $(( ${frames:-2} - half )) ] && cmp '$work/dec_killed/frame_$(printf %05d $half).ply' '$work/dec_killed_seek/frame_$(printf %05d $half).ply'"

# Bad input.
expect_error "missing file" "cannot|no such|not a readable" "$facecast" decode "$work/nope.mkv" --out "$work/x"
head -c 100000 /dev/urandom > "$work/garbage.mkv"
expect_error "garbage file" "not a readable|not a facecast|invalid" "$facecast" inspect "$work/garbage.mkv"
head -c 3000 "$work/a.mkv" > "$work/short.mkv"
expect_error "truncated header" "not a|no complete|invalid|attachment" "$facecast" decode "$work/short.mkv" --out "$work/x"
ffmpeg -v error -f lavfi -i testsrc=size=64x64:rate=25 -frames:v 5 -c:v ffv1 "$work/plain.mkv" 2>/dev/null &&
  expect_error "a Matroska file that is not facecast" "not a facecast" "$facecast" inspect "$work/plain.mkv"
expect_error "unknown codec" "unknown codec" "$facecast" encode "$work/seq" -o "$work/b.mkv" --texture-codec mpeg2
expect_error "lossy x264 refused" "cannot code losslessly|lossy" "$facecast" encode "$work/seq" -o "$work/b.mkv" --displacement-codec x264
expect_error "bad gop" "gop" "$facecast" encode "$work/seq" -o "$work/b.mkv" --gop 0
expect_error "unknown option" "unknown option" "$facecast" decode --bogus
expect_error "unknown command" "unknown command" "$facecast" frobnicate
expect_error "sequence folder missing" "not a sequence folder" "$facecast" encode "$work/none" -o "$work/b.mkv"
# Audio: an Opus track from any audio file, in sync with the frames, decoded back to WAV.
ffmpeg -v error -f lavfi -i "anoisesrc=d=0.5:c=pink:a=0.3" -ar 22050 "$work/a.wav" 2>/dev/null
check "encode --audio" "$facecast" encode "$work/seq" -o "$work/audio.mkv" --audio "$work/a.wav"
check "inspect shows the audio packets" bash -c "'$facecast' inspect '$work/audio.mkv' --json | grep -qE '\"audio_packets\": (2[4-9]|[3-9][0-9])'"
check "ffprobe sees an Opus track" bash -c "ffprobe -v error -show_entries stream=codec_name '$work/audio.mkv' | grep -q opus"
check "decode --audio" "$facecast" decode "$work/audio.mkv" --out "$work/dec_audio" --audio "$work/back.wav"
check "decode --start --audio" bash -c "'$facecast' decode '$work/audio.mkv' --start 0.2 --out '$work/dec_audio_seek' --audio '$work/back_seek.wav' >/dev/null && [ \$(find '$work/dec_audio_seek' -name 'frame_*.ply' | wc -l) -eq 7 ] && test -s '$work/back_seek.wav'"
check "decoded audio is 48 kHz WAV" bash -c "ffprobe -v error -show_entries stream=sample_rate '$work/back.wav' | grep -q 48000"
expect_error "text file as audio" "audio|invalid|not" "$facecast" encode "$work/seq" -o "$work/b.mkv" --audio "$work/seq/sequence.txt"
expect_error "decode --audio of a silent archive" "no audio track" "$facecast" decode "$work/a.mkv" --out "$work/x" --audio "$work/x.wav"
# The load test (network builds): a short run gives figures; impossible settings are refused.
if "$facecast" --help | grep -q loadtest; then
  check "loadtest runs" bash -c "'$facecast' loadtest --subscribers 8 --stalled 1 --seconds 1 --json | grep -q '\"delivered_fps\"'"
  expect_error "loadtest with every subscriber stalled" "stalled" "$facecast" loadtest --subscribers 4 --stalled 4 --seconds 1
fi
sed -i 's/format_version: 1/format_version: 99/' "$work/seq/sequence.txt"
expect_error "sequence of unknown version" "version" "$facecast" encode "$work/seq" -o "$work/b.mkv"
check "--help exits 0" "$facecast" encode --help

[ "$failures" -eq 0 ] && echo "all CLI checks passed"
exit $failures
