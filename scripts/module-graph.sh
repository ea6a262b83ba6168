#!/usr/bin/env bash
# Prints the dependency graph of facecast's own CMake targets (libraries and programs, no
# tests) as a Mermaid flowchart, generated from the build by `cmake --graphviz`; docs/
# architecture.md embeds its output. Configures a throw-away build folder (no compiling).
#   scripts/module-graph.sh > graph.mmd
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cat > "$work/CMakeGraphVizOptions.cmake" <<'OPTIONS'
set(GRAPHVIZ_EXTERNAL_LIBS OFF)
set(GRAPHVIZ_GENERATE_PER_TARGET OFF)
set(GRAPHVIZ_GENERATE_DEPENDERS OFF)
set(GRAPHVIZ_IGNORE_TARGETS "_test$;_replay$;^fuzz_;facecast_make_corpus;facecast_fuzz_handshake;facecast_build_flags")
OPTIONS
cmake -S "$root" -B "$work" -G Ninja -DBUILD_TESTING=OFF --graphviz="$work/deps.dot" >/dev/null
# node IDs → names, then edges between facecast targets (alias names shown as facecast::x).
awk '
  /^[ \t]*"node[0-9]+" \[ label = / {
    id = $1; gsub(/"/, "", id)
    match($0, /label = "[^"]*"/); name = substr($0, RSTART + 9, RLENGTH - 10)
    gsub(/\\n/, "", name); sub(/\(.*\)$/, "", name)
    names[id] = name
  }
  /->/ {
    from = $1; to = $3; gsub(/"/, "", from); gsub(/"/, "", to)
    edges[++n] = from " " to
  }
  function pretty(s) {
    if (s ~ /^facecast_/) { sub(/^facecast_/, "facecast::", s) }
    return s
  }
  function ident(s) { gsub(/-/, "_dash_", s); gsub(/[^A-Za-z0-9_]/, "_", s); return s }
  END {
    print "flowchart BT"
    for (k = 1; k <= n; ++k) {
      split(edges[k], e, " ")
      a = names[e[1]]; b = names[e[2]]
      if (a !~ /^facecast/ || b !~ /^facecast/) continue
      if (a == b) continue
      print "  " ident(a) "[\"" pretty(a) "\"] --> " ident(b) "[\"" pretty(b) "\"]"
    }
  }' "$work/deps.dot" | sort -u | sort -r
