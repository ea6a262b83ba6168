#!/usr/bin/env bash
# CLI checks of visual speech synthesis: eval speech trains and saves a small library, speak
# turns audio + viseme timing into an archive and meshes, and every bad input exits non-zero
# with a message (usage errors 2, bad data 1).
set -u
FACECAST=${1:?usage: speak_cli_test.sh path/to/facecast}
WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT
failures=0
expect() {  # expect CODE description command...
  local want=$1 what=$2
  shift 2
  "$@" >"$WORK/out" 2>"$WORK/err"
  local got=$?
  if [ "$got" != "$want" ]; then
    echo "FAIL: $what: exit $got, expected $want"; cat "$WORK/err"; failures=$((failures + 1))
  else
    echo "ok: $what"
  fi
}

# A 2 s 16 kHz mono WAV of low noise (the timing comes from a file, so content is irrelevant).
{
  printf 'RIFF'; printf '\x24\xfa\x00\x00'; printf 'WAVEfmt '
  printf '\x10\x00\x00\x00\x01\x00\x01\x00\x80\x3e\x00\x00\x00\x7d\x00\x00\x02\x00\x10\x00'
  printf 'data'; printf '\x00\xfa\x00\x00'
  head -c 64000 /dev/urandom | tr '\000-\377' '\000-\017\360-\377\000-\017\360-\377\000-\017\360-\377\000-\017\360-\377\000-\017\360-\377\000-\017\360-\377\000-\017\360-\377\000-\017\360-\377'
} >"$WORK/in.wav"
printf '0 0.3 sil\n0.3 0.45 p\n0.45 0.7 aa\n0.7 0.85 m\n0.85 1.1 uw\n1.1 1.6 0\n' >"$WORK/ok.vis"

expect 0 "eval speech --help" "$FACECAST" eval speech --help
expect 0 "eval speech trains a small library" \
  "$FACECAST" eval speech --map-size 32 --texture-size 64 --json --save-library "$WORK/lib.fcvl"
grep -q '"methods"' "$WORK/out" || { echo "FAIL: eval speech JSON has no methods"; failures=$((failures + 1)); }
grep -q '"total_kbit_per_s"' "$WORK/out" || { echo "FAIL: eval speech JSON has no viseme mode"; failures=$((failures + 1)); }
expect 0 "speak with a viseme file" \
  "$FACECAST" speak "$WORK/in.wav" --library "$WORK/lib.fcvl" --visemes "$WORK/ok.vis" \
  -o "$WORK/out.mkv" --meshes "$WORK/meshes" --json
[ -s "$WORK/out.mkv" ] && [ -s "$WORK/out.wav" ] && [ "$(ls "$WORK/meshes" | wc -l)" = 40 ] ||
  { echo "FAIL: speak outputs missing"; failures=$((failures + 1)); }
expect 0 "the archive decodes" "$FACECAST" decode "$WORK/out.mkv" --out "$WORK/decoded" \
  --audio "$WORK/decoded.wav"
# The audio is the archive's Opus track, in sync with the 40 frames (1.6 s, 80 packets of
# 20 ms, the rest of the 2 s clip trimmed to half a second past the last frame).
packets=$("$FACECAST" inspect "$WORK/out.mkv" --json | sed -n 's/.*"audio_packets": \([0-9]*\).*/\1/p')
[ -n "$packets" ] && [ "$packets" -ge 80 ] && [ "$packets" -le 106 ] && [ -s "$WORK/decoded.wav" ] ||
  { echo "FAIL: archive audio track ($packets packets)"; failures=$((failures + 1)); }
expect 0 "speak --crossfade" "$FACECAST" speak "$WORK/in.wav" --library "$WORK/lib.fcvl" \
  --visemes "$WORK/ok.vis" -o "$WORK/cf.mkv" --crossfade

expect 2 "speak without arguments" "$FACECAST" speak
expect 2 "speak with an unknown flag" "$FACECAST" speak "$WORK/in.wav" --bogus
head -c 3000 "$WORK/lib.fcvl" >"$WORK/cut.fcvl"
expect 1 "truncated library" "$FACECAST" speak "$WORK/in.wav" --library "$WORK/cut.fcvl" \
  --visemes "$WORK/ok.vis" -o "$WORK/x.mkv"
expect 1 "a WAV as library" "$FACECAST" speak "$WORK/in.wav" --library "$WORK/in.wav" \
  --visemes "$WORK/ok.vis" -o "$WORK/x.mkv"
head -c 200 /dev/urandom >"$WORK/noise.bin"
expect 1 "unreadable audio" "$FACECAST" speak "$WORK/noise.bin" --library "$WORK/lib.fcvl" \
  --visemes "$WORK/ok.vis" -o "$WORK/x.mkv"
printf '0 0.3 sil\n0.3 0.2 aa\n' >"$WORK/backwards.vis"
expect 1 "viseme times going backwards" "$FACECAST" speak "$WORK/in.wav" --library "$WORK/lib.fcvl" \
  --visemes "$WORK/backwards.vis" -o "$WORK/x.mkv"
printf '0 0.3 sil\n0.3 0.5 xyz\n' >"$WORK/unknown.vis"
expect 1 "unknown viseme" "$FACECAST" speak "$WORK/in.wav" --library "$WORK/lib.fcvl" \
  --visemes "$WORK/unknown.vis" -o "$WORK/x.mkv"
printf '0 9 sil\n' >"$WORK/long.vis"
expect 1 "timing longer than the audio" "$FACECAST" speak "$WORK/in.wav" --library "$WORK/lib.fcvl" \
  --visemes "$WORK/long.vis" -o "$WORK/x.mkv"
cp "$WORK/in.wav" "$WORK/same.wav"
expect 1 "output would overwrite the input audio" "$FACECAST" speak "$WORK/same.wav" \
  --library "$WORK/lib.fcvl" --visemes "$WORK/ok.vis" -o "$WORK/same.mkv"
expect 1 "bench speak with a bad size" "$FACECAST" bench speak --map-size 3

if [ "$failures" != 0 ]; then echo "$failures failure(s)"; exit 1; fi
echo "all speak CLI checks passed"
