#!/bin/bash
# Stages the finished cells of the four plans (never a running one): deletes their lock,
# checkpoint and blob files and `git add`s each finished cell's folder.
#   tools/commit-cells.sh APPO_BINARY        (from the repository's root)
set -eu
APPO=$1
R=results/2026-12-20-table1
for pr in plan:runs fig4:runs fig5:runs long:runs-1e7; do
  p=${pr%%:*} out=${pr#*:}
  "$APPO" sweep status "$R/$p.toml" | awk -v o="$out" '$3=="done"{print o "/" $2}'
done | sort -u | while read -r c; do
  d="$R/$c"
  rm -f "$d/run.lock" "$d/sweep.lock" "$d/checkpoint.bin" "$d/policy.blob"
  git add "$d"
done
