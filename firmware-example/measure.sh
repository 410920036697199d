#!/usr/bin/env bash
# Prints the figures kept in SIZES.md, for the 64×64 and the 16×16 policy (obs 60, act 2):
#   - flash and static RAM of the release image (arm-none-eabi-size);
#   - peak stack of the whole run and of the on-device learning run: the lowest address stored
#     to, as the QEMU plugin qemu-plugin/insn_window.c sees it (the stack starts at the top of RAM);
#   - peak stack of one inference, by stack painting (the `measure` feature, src/measure.rs);
#   - instructions per inference, counted by the plugin between two marker functions, MACs per
#     instruction, the instruction mix of one inference and a cycle estimate from it.
# Needs qemu-system-arm, gcc and binutils-arm-none-eabi (installed when missing).
# Usage: firmware-example/measure.sh
set -euo pipefail
cd "$(dirname "$0")"

bash ../scripts/setup-test-deps.sh >/dev/null
if ! command -v arm-none-eabi-size >/dev/null 2>&1; then
    apt-get install -y -qq --no-install-recommends binutils-arm-none-eabi >/dev/null ||
        { apt-get update -qq && apt-get install -y -qq --no-install-recommends binutils-arm-none-eabi >/dev/null; }
fi

export CARGO_TARGET_DIR="$PWD/target"
unset RUSTFLAGS CARGO_ENCODED_RUSTFLAGS APPO_BLOB
work="$CARGO_TARGET_DIR/measure"
mkdir -p "$work"
gcc -shared -fPIC -O2 -Wall -o "$work/insn_window.so" qemu-plugin/insn_window.c
elf="$CARGO_TARGET_DIR/thumbv7em-none-eabihf/release/appo-firmware"
ram_lo=0x20000000
ram_hi=0x20400000 # mps2-an386: 4 MiB of RAM at 0x20000000
mix_probe=4       # a Gaussian probe observation (src/probe.rs)

ratio() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.3f", a / b }'; }
symbol() { arm-none-eabi-nm "$1" | awk -v name="$2" '$3 == name { print "0x" $1 }'; }
# Depth below the top of RAM of the lowest store a plugin line reports.
depth() { echo $((ram_hi - $(sed -n "s/^$1.*lowest_store=\(0x[0-9a-f]*\)$/\1/p" "$2"))); }

# Runs an image under the plugin: stdout in $work/NAME.out, the plugin's report in $work/NAME.log.
qemu() {
    local name=$1 image=$2 args=$3
    timeout 600 qemu-system-arm -machine mps2-an386 -cpu cortex-m4 -nographic -monitor none \
        -serial none -semihosting-config enable=on,target=native -d plugin -D "$work/$name.log" \
        -plugin "$work/insn_window.so,ram_lo=$ram_lo,ram_hi=$ram_hi$args" \
        -kernel "$image" >"$work/$name.out"
}

for hidden in 64 16; do
    features=""
    [ "$hidden" = 16 ] && features="hidden-16"
    obs=60 act=2
    macs=$((obs * hidden + hidden * hidden + hidden * act))
    echo "== policy obs $obs, hidden ${hidden}x$hidden, act $act: $macs MACs per inference"

    cargo build --release --quiet --features "$features"
    cp "$elf" "$work/h$hidden.elf"
    read -r text data bss < <(arm-none-eabi-size "$work/h$hidden.elf" | awk 'NR == 2 { print $1, $2, $3 }')
    qemu "h$hidden" "$work/h$hidden.elf" ""
    echo "flash (text + data)          $((text + data)) bytes"
    echo "static RAM (data + bss)      $((data + bss)) bytes"
    echo "peak stack, whole run        $(depth insn_total "$work/h$hidden.log") bytes"
    echo "instructions, whole run      $(sed -n 's/^insn_total insns=\([0-9]*\).*/\1/p' "$work/h$hidden.log")"

    cargo build --release --quiet --features "measure${features:+,$features}"
    cp "$elf" "$work/h$hidden-measure.elf"
    begin=$(symbol "$work/h$hidden-measure.elf" appo_window_begin)
    end=$(symbol "$work/h$hidden-measure.elf" appo_window_end)
    qemu "h$hidden-measure" "$work/h$hidden-measure.elf" ",begin=$begin,end=$end,mix=$mix_probe"
    log="$work/h$hidden-measure.log"

    # Windows 0..7 are the probe inferences in order (probe 3 is refused before any arithmetic);
    # window 8 is the on-device learning run.
    while read -r _ probe painted && read -r _ window insns _ <&3; do
        painted=${painted#bytes=} insns=${insns#insns=}
        [ "$probe" = "$window" ] || { echo "window $window is not probe $probe" >&2; exit 1; }
        if [ "$probe" = 3 ]; then
            printf 'probe 3, refused            %6d instructions, stack %d bytes\n' "$insns" "$painted"
        else
            printf 'probe %d inference           %6d instructions, %s MACs/instruction, stack %d bytes\n' \
                "$probe" "$insns" "$(ratio "$macs" "$insns")" "$painted"
        fi
    done < <(grep '^stack ' "$work/h$hidden-measure.out") 3< <(grep '^insn_window [0-7] ' "$log")
    echo "on-device learning run       $(sed -n 's/^insn_window 8 insns=\([0-9]*\).*/\1/p' "$log") instructions, peak stack $(depth 'insn_window 8' "$log") bytes"

    # Cycle estimate from the mix of one inference, with the Cortex-M4 TRM's timings: VLDR/VSTR
    # and LDR/STR 2 cycles (no pipelining credited), VMLA/VFMA 3, VDIV/VSQRT 14, branches 2
    # (taken or not), everything else 1. QEMU itself counts no cycles.
    echo "instruction mix of probe $mix_probe (top 8) and cycle estimate:"
    grep '^insn_mix ' "$log" | sort -k3,3nr | awk -v macs="$macs" '
        function cycles(m) {
            if (m ~ /^v(ldr|str)/ || m ~ /^(ldr|str)/) return 2
            if (m ~ /^v(n?ml[as]|fn?m[as])/) return 3
            if (m ~ /^v(div|sqrt)/) return 14
            if (m ~ /^(b|bl|bx|cb)/ && m !~ /^bic/) return 2
            return 1
        }
        { total += $3 * cycles($2); if (NR <= 8) printf "  %-12s %6d\n", $2, $3 }
        END { printf "  ~%d cycles: %.2f MACs/cycle (floor: 1)\n", total, macs / total }'
done
