#!/bin/bash
# One worker: takes the next unclaimed "PLAN INDEX VARIANT" line of QUEUE, claims it by mkdir in
# CLAIMS, runs that cell of PLAN (a path) with the binary of VARIANT at nice 19 on one thread and
# logs it to CLAIMS/done.log. Two workers for two cores.
#   worker.sh QUEUE CLAIMS      (binaries: /tmp/var-target-VARIANT/release/appo)
set -u
QUEUE=$1 CLAIMS=$2
while true; do
  got=""
  while read -r plan idx var; do
    [ -z "$plan" ] && continue
    key="$(basename "$plan" .toml)-$idx"
    if mkdir "$CLAIMS/$key" 2>/dev/null; then got="$plan $idx $var"; break; fi
  done < "$QUEUE"
  [ -z "$got" ] && exit 0
  set -- $got
  t0=$(date +%s)
  nice -n 19 "/tmp/var-target-$3/release/appo" sweep run "$1" --cell "$2" --threads 1 > "$CLAIMS/$key/log" 2>&1
  echo "$(date -u +%FT%TZ) $key rc=$? $(( $(date +%s) - t0 ))s" >> "$CLAIMS/done.log"
done
