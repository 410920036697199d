#!/usr/bin/env bash
# ant-run and humanoid-run random-action throughput (resets included) next to Safety-Gymnasium's
# AntVelocity and HumanoidVelocity, in the same run on one core, interleaved: appo, peer, appo,
# peer, … for ROUNDS rounds, each line with the load average beside it. The peer is
# ../shared/peers/env_bench.py in the venv of ../shared/peers/setup.sh (default
# ~/.cache/appo-peers). Both sides print steps/s over wall-clock time and over the process's CPU
# time (user + system), resets included: on a loaded machine the CPU-time figures are the ones
# to compare.
# Usage: scripts/run-bench.sh [ROUNDS] [APPO_STEPS] [PEER_STEPS] [CORE]   (default 3 100000 20000 1)
# APPO_BIN=path runs another build of env_throughput (e.g. main's, for a before/after).
set -euo pipefail
rounds=${1:-3}
appo_steps=${2:-100000}
peer_steps=${3:-20000}
core=${4:-1}
here=$(cd "$(dirname "$0")/.." && pwd)
peers=${PEERS:-$here/../shared/peers}
python=${PEER_PYTHON:-$HOME/.cache/appo-peers/bin/python}
bin=${APPO_BIN:-$here/target/release/examples/env_throughput}
if [ -z "${APPO_BIN:-}" ]; then
    (cd "$here" && cargo build --release -q -p appo-host --example env_throughput)
fi
[ -x "$python" ] || { echo "no peer venv at $python: run $peers/setup.sh" >&2; exit 2; }
for round in $(seq "$rounds"); do
    echo "== round $round, load $(cut -d' ' -f1-3 /proc/loadavg)"
    for task in ant-run humanoid-run; do
        times=$(mktemp)
        line=$( { TIMEFORMAT='%U %S'; time taskset -c "$core" "$bin" "$appo_steps" "$task"; } 2>"$times" | sed -n 2p)
        read -r user sys <"$times"; rm -f "$times"
        echo "$line" | awk -v n="$appo_steps" -v cpu="$(echo "$user + $sys" | bc -l)" \
            '{printf "appo %-12s wall %6d steps/s, cpu %6.0f steps/s\n", $1, $2, n / cpu}'
    done
    echo "   load $(cut -d' ' -f1-3 /proc/loadavg)"
    taskset -c "$core" "$python" "$peers/env_bench.py" "$peer_steps" 1 \
        SafetyAntVelocity-v1,SafetyHumanoidVelocity-v1 2>/dev/null |
        awk '/^CPU-time based/{c=1; next} /^Wall-clock/{c=0; w=1; next}
             c && /^Safety/{cpu[$1]=$2} w && /^Safety/{printf "peer %-26s wall %6d steps/s, cpu %6d steps/s\n", $1, $8, cpu[$1]}'
    echo "   load $(cut -d' ' -f1-3 /proc/loadavg)"
done
