#!/usr/bin/env bash
# Guards the figures of `facecast eval filter` that docs/analysis.md reports (Table 5.2 and
# fig. 5.20 rows, denoising before coding): each region no worse than unfiltered, the rigid
# part and the texture improved, the Table 5.2 (4, 10) rows.
set -u
FACECAST="$1"
JSON="$(mktemp)"
trap 'rm -f "$JSON"' EXIT
fail() { echo "FAIL: $*"; exit 1; }
"$FACECAST" eval filter --json > "$JSON" || fail "eval filter"
# region NAME KEY: a number of the object "NAME": {...}
region() { grep -o "\"$1\": {[^}]*}" "$JSON" | grep -o "\"$2\": [-0-9.e+]*" | awk '{print $2}'; }
row() { grep -o "{\"spatial\": $1, \"temporal\": $2, [^}]*}" "$JSON" | grep -o "\"$3\": [-0-9.e+]*" | awk '{print $2}'; }
# check A OP B: awk comparison of two numbers, with a message
check() { awk -v a="$1" -v b="$3" "BEGIN { exit !(a $2 b) }" || fail "$4: $1 $2 $3 does not hold"; }
none_mouth=$(region head_unfiltered mouth_rms_mm); none_rigid=$(region head_unfiltered rigid_rms_mm)
[ -n "$none_mouth" ] && [ -n "$none_rigid" ] || fail "no unfiltered figures"
# The thesis's filters as written make the mouth worse (the reason for the motion-adaptive one).
check "$(region head_adaptive_gmax10 mouth_rms_mm)" ">" "$none_mouth" "thesis adaptive filter, mouth"
for f in head_motion_adaptive head_denoiser_causal head_denoiser_lookahead5; do
  m=$(region $f mouth_rms_mm); r=$(region $f rigid_rms_mm)
  check "$m" "<=" "$(awk -v a="$none_mouth" 'BEGIN { print a * 1.0 + 0.01 }')" "$f mouth never worse"
  check "$r" "<" "$(awk -v a="$none_rigid" 'BEGIN { print a * 0.45 }')" "$f rigid part gain"
done
# Table 5.2 (4, 10): the thesis's filter as written (0.272 mm, thesis 0.312) and the
# motion-adaptive one (0.307 mm: its agreement kernels average less on the static sphere).
check "$(row 4 10 rms_mm)" "<" 0.28 "Table 5.2 (4, 10) as written"
check "$(row 4 10 motion_adaptive_rms_mm)" "<" 0.32 "Table 5.2 (4, 10) motion-adaptive"
# Texture: PSNR gain on the whole map, none lost in the mouth.
t() { grep -o "\"texture_psnr_db\": {[^}]*}" "$JSON" | grep -o "\"$1\": [-0-9.e+]*" | awk '{print $2}'; }
for f in offline causal lookahead5; do
  check "$(t $f)" ">" "$(awk -v a="$(t unfiltered)" 'BEGIN { print a + 6 }')" "texture $f gain"
  check "$(t ${f}_mouth)" ">=" "$(awk -v a="$(t unfiltered_mouth)" 'BEGIN { print a - 0.1 }')" "texture $f mouth"
done
echo "eval filter figures hold"
