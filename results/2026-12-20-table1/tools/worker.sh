#!/bin/bash
# One worker of the parts run so far: takes the next unclaimed "PLAN INDEX" line of QUEUE (plans of
# this folder), claims it by mkdir in CLAIMS, runs that cell at nice 19 on one thread, logs it to
# CLAIMS/done.log. Run two for two cores; `touch CLAIMS/STOP` ends each after its current cell.
#   tools/worker.sh QUEUE CLAIMS APPO_BINARY        (from the repository's root)
set -u
QUEUE=$1 CLAIMS=$2 APPO=$3
HERE=results/2026-12-20-table1
while true; do
  [ -e "$CLAIMS/STOP" ] && exit 0
  got=""
  while read -r plan idx; do
    [ -z "$plan" ] && continue
    key="$(basename "$plan" .toml)-$idx"
    if mkdir "$CLAIMS/$key" 2>/dev/null; then got="$plan $idx"; break; fi
  done < "$QUEUE"
  [ -z "$got" ] && exit 0
  set -- $got
  t0=$(date +%s)
  nice -n 19 "$APPO" sweep run "$HERE/$1" --cell "$2" --threads 1 > "$CLAIMS/$key/log" 2>&1
  rc=$?
  echo "$(date -u +%FT%TZ) $key rc=$rc $(( $(date +%s) - t0 ))s" >> "$CLAIMS/done.log"
done
