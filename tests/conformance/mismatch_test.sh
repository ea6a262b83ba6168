#!/usr/bin/env bash
# A decoder whose output differs from a vector's md5 must make `facecast conformance` fail:
# tamper one recorded md5 in a copy of the vectors and expect exit status 1 and a FAIL line.
set -euo pipefail
facecast=$1
vectors=$2
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cp "$vectors"/* "$work"/
sed -i '0,/mesh_md5=[0-9a-f]*/s//mesh_md5=00000000000000000000000000000000/' "$work/vectors.txt"
set +e
output=$("$facecast" conformance "$work" 2>&1)
status=$?
set -e
echo "$output"
[ "$status" -eq 1 ] || { echo "expected exit 1, got $status"; exit 1; }
grep -q '^FAIL ' <<<"$output" || { echo "expected a FAIL line"; exit 1; }
# A vector cut short must fail too.
cp "$vectors"/* "$work"/
first=$(awk '/^vector/ {print $2; exit}' "$work/vectors.txt")
truncate -s 5000 "$work/$first"
set +e
"$facecast" conformance "$work" >/dev/null 2>&1
status=$?
set -e
[ "$status" -eq 1 ] || { echo "truncated vector: expected exit 1, got $status"; exit 1; }
echo "ok"
