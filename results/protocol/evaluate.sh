#!/usr/bin/env bash
# The evaluation protocol's tables (vt_drake/rl/evaluation.py PROTOCOLS): each row below on the three
# report seed sets (6, 7, 8 x 10^6; 50 episodes each, 500 steps to complete, then a 2 s hold in control),
# at 2 mm (the square scenario) and 1 mm; outputs in results/protocol/<row>/. ROW evaluates the mean
# action (the headline), ROW+stochastic the policy sampling its actions (beside it). A row is a
# policy name, a committed checkpoint, or a committed training run folder, whose policy.pt (git-ignored:
# it bundles the representation) is remade from its trpo.zip into logs/protocol/<row>/ first.
# Resumable: a (row, clearance) whose pooled file exists is skipped. After each, the table is regenerated
# (python -m vt_drake.experiments.protocol), so results/ can be committed as it stands at any time.
# Usage: bash results/protocol/evaluate.sh [ROW ...]   (default: every row, in the order below)
set -euo pipefail
cd "$(dirname "$0")/../.."
HOLE=results/hole/policy-zhole-head-lead-slow8
ABLATION=results/safety/ablation
declare -A POLICY=(
    [shipped]=learned-locator
    [heuristic]=heuristic
    [oracle]=results/safety/oracle-dagger/clone.pt
    [hole-head-lead-seed0]=run:$HOLE
    [hole-head-lead-seed1]=run:$HOLE-seed1
    [hole-head-lead-seed2]=run:$HOLE-seed2
    [self-supervised-seed0]=run:results/belief/head-first-search-pitch1-seed0
    [self-supervised-seed1]=run:results/belief/head-first-search-pitch1-seed1
    [self-supervised-seed2]=run:results/belief/head-first-search-pitch1-seed2
)
ORDER=(shipped heuristic oracle hole-head-lead-seed0 hole-head-lead-seed1 hole-head-lead-seed2 shipped+stochastic)
ORDER+=(self-supervised-seed0 self-supervised-seed1 self-supervised-seed2)
for cell in full-seed0 full-seed1 full-seed2 no_haptics-seed0 no_haptics-seed1 no_haptics-seed2 locator-seed0 \
    locator-seed1 state-seed0 state-seed1 no_vision-seed0 no_vision-seed1 no_vision_no_haptics-seed0 \
    no_vision_no_haptics-seed1; do
    POLICY[ablation-$cell]=run:$ABLATION/$cell/policy
    ORDER+=("ablation-$cell")
done
ORDER+=(hole-head-lead-seed0+stochastic hole-head-lead-seed1+stochastic hole-head-lead-seed2+stochastic)
ORDER+=(oracle+stochastic)
ROWS=("$@")
[ ${#ROWS[@]} -gt 0 ] || ROWS=("${ORDER[@]}")
for entry in "${ROWS[@]}"; do
    row=${entry%+stochastic}
    mode=mean && [ "$row" != "$entry" ] && mode=stochastic
    policy=${POLICY[$row]:?"unknown row $row"}
    if [[ $policy == run:* ]]; then  # a finished run: its policy.pt from trpo.zip, in a copy of the folder
        run=${policy#run:}
        copy=logs/protocol/$row
        if [ ! -f "$copy/policy.pt" ]; then
            rm -rf "$copy" && mkdir -p "$(dirname "$copy")" && cp -r "$run" "$copy"
            .venv/bin/vt-train-policy --config "$run/config.json" --out "$copy" > "$copy.export.log"
        fi
        policy=$copy/policy.pt
    fi
    stem=$(basename "$policy" .pt)
    [ "$policy" = learned-locator ] && stem=policy  # vt-evaluate names the shipped policy by its file, policy.pt
    for clearance in "" 0.001; do
        suffix=${clearance:+-1mm}
        out=results/protocol/$row
        [ -f "$out/$stem.report-$mode$suffix-pooled.json" ] && continue
        flags=(--protocol report ${clearance:+--clearance $clearance})
        [ $mode = stochastic ] && flags+=(--stochastic)
        .venv/bin/vt-evaluate --policy "$policy" "${flags[@]}" --out "$out"
        .venv/bin/python -m vt_drake.experiments.protocol > /dev/null  # the table always matches the results
    done
done
