#!/usr/bin/env bash
# A/B timing of gigavox binaries or options: `crates/gigavox-bench/scripts/ab.sh LABEL "GIGAVOX_BIN render ARGS" [LABEL "…"]…`
# runs every command 3 times, alternating them (so the machine's load drifts over all alike), and prints
# the median of "rendering … ms" (the time spent casting rays over all passes of the still; producing
# bricks and writing the PNG are not in it) for each.
set -euo pipefail
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d)}"
out="$(mktemp -d)"
labels=() cmds=()
while [ $# -ge 2 ]; do labels+=("$1"); cmds+=("$2"); shift 2; done
declare -A res
for _ in 1 2 3; do
    for k in "${!cmds[@]}"; do
        ms=$(${cmds[$k]} -o "$out/ab.png" 2>&1 | tail -1 | grep -o "rendering [0-9.]* ms" | grep -o "[0-9.]*")
        res[$k]="${res[$k]:-} $ms"
    done
done
for k in "${!cmds[@]}"; do
    echo "${labels[$k]}: ${res[$k]} | median $(echo ${res[$k]} | tr ' ' '\n' | sort -n | sed -n 2p) ms"
done
rm -rf "$out"
