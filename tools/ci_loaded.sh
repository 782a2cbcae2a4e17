#!/usr/bin/env bash
# The CI command (.ci/run) on fresh clones of one commit, as issue #31 asks to show it:
# N runs in a row, then one at nice 19 beside two busy loops.  The busy loops get a session
# of their own (setsid: their own scheduler autogroup, a neighbour's job), so the suite gets
# about half the machine; nothing else should run meanwhile (anything in the suite's own
# group outranks a nice-19 run and starves it).  Each clone gets an empty cache, as a fresh
# machine has.  One line per run in OUT.
#
#   tools/ci_loaded.sh [COMMIT] [RUNS] [OUT]        # defaults: HEAD, 5, ci-loaded.txt
set -u
REPO=$(cd "$(dirname "$0")/.." && pwd)
COMMIT=$(git -C "$REPO" rev-parse "${1:-HEAD}")
RUNS=${2:-5}
OUT=$(realpath -m "${3:-ci-loaded.txt}")
WORK=$(mktemp -d /tmp/flywing-ci.XXXX)
echo "commit $COMMIT, $RUNS runs then one beside two busy loops, from $(date -u +%T)" >> "$OUT"
for i in $(seq 1 "$RUNS") hog; do
  d=$WORK/run-$i
  git clone -q "$REPO" "$d" && git -C "$d" checkout -q "$COMMIT"
  mkdir -p "$d.cache"
  t0=$(date +%s)
  if [ "$i" = hog ]; then
    setsid bash -c 'while :; do :; done' & h1=$!
    setsid bash -c 'while :; do :; done' & h2=$!
    (cd "$d" && XDG_CACHE_HOME=$d.cache nice -n 19 .ci/run > "$d.log" 2>&1); rc=$?
    kill "$h1" "$h2" 2>/dev/null; pkill -f "while :; do :; done"
  else
    (cd "$d" && XDG_CACHE_HOME=$d.cache .ci/run > "$d.log" 2>&1); rc=$?
  fi
  echo "run $i: rc=$rc in $(( $(date +%s) - t0 )) s: $(tail -1 "$d.log")" >> "$OUT"
done
