#!/usr/bin/env bash
# CLI checks of `facecast phonemes` and `facecast eval phonemes`: output, JSON, exit codes
# for good input, unreadable input, usage errors and a mismatched transcript under --strict.
set -u
facecast=$1
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
fail() { echo "FAIL: $*"; exit 1; }

"$facecast" eval phonemes --sentences 2 --no-recognition --save "$dir" --json > "$dir/eval.json" \
  || fail "eval phonemes exit $?"
grep -q '"mean_boundary_error_ms"' "$dir/eval.json" || fail "eval JSON lacks the boundary error"
grep -q 'no accuracy figure' "$dir/eval.json" || fail "eval JSON lacks the thesis statement"
[ -s "$dir/sentence2.wav" ] && [ -s "$dir/sentence2.truth.tsv" ] || fail "--save wrote nothing"

text=$(cat "$dir/sentence2.txt")
"$facecast" phonemes "$dir/sentence2.wav" --transcript "$text" --json > "$dir/a.json" \
  || fail "phonemes exit $?"
grep -q '"mode": "aligned"' "$dir/a.json" || fail "not aligned"
grep -q '"low_confidence": false' "$dir/a.json" || fail "matched transcript flagged"
grep -q '"phoneme": "b"' "$dir/a.json" || fail "no phoneme b in 'the birch canoe'"
"$facecast" phonemes "$dir/sentence2.wav" | grep -q 'recognized' || fail "recognition output"

# A wrong transcript: flagged (exit 0 with a warning), or exit 1 under --strict / if refused.
"$facecast" phonemes "$dir/sentence1.wav" --transcript "rice is often served in round bowls" \
  --strict > /dev/null 2> "$dir/err.txt"
[ $? -eq 1 ] || fail "mismatched transcript with --strict did not exit 1"
grep -qi 'warning\|error' "$dir/err.txt" || fail "no warning for a mismatched transcript"

# Unreadable, empty and missing input; usage errors.
echo "not audio" > "$dir/bad.wav"
: > "$dir/empty.wav"
for f in "$dir/bad.wav" "$dir/empty.wav" "$dir/missing.wav"; do
  "$facecast" phonemes "$f" > /dev/null 2> "$dir/err.txt"
  [ $? -eq 1 ] || fail "$f: expected exit 1"
  grep -q 'error:' "$dir/err.txt" || fail "$f: no error message"
done
"$facecast" phonemes > /dev/null 2>&1
[ $? -eq 2 ] || fail "no file: expected usage error 2"
"$facecast" phonemes --help | grep -q 'transcript' || fail "--help"
echo "speech CLI checks passed"
