#!/bin/bash
# Stages the finished cells of the three plans (never a running one): deletes their lock,
# checkpoint and blob files and `git add`s each finished cell's folder.
#   tools/commit-cells.sh APPO_BINARY        (from the repository's root)
set -eu
APPO=$1
R=results/2026-12-20-table1
for p in plan fig4 fig5; do
  "$APPO" sweep status "$R/$p.toml" | awk '$3=="done"{print $2}'
done | sort -u | while read -r c; do
  d="$R/runs/$c"
  rm -f "$d/run.lock" "$d/sweep.lock" "$d/checkpoint.bin" "$d/policy.blob"
  git add "$d"
done
