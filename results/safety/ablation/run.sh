#!/bin/bash
# The modality ablation under the protective stop (the force-limit issue, item 4): each row is the shipped
# Full policy's recipe (results/safety/README.md, full-dagger) with the row's representation and
# observation, cloned only (--episodes 0: the policy the shipped one is, no TRPO update), then held out on
# the three 50-seed sets at 2 mm and 1 mm. Usage, from the repository root (each job resumes or is skipped
# when done):
#     results/safety/ablation/run.sh ROW-seedS ...    ROW: full no_vision no_haptics no_vision_no_haptics locator oracle
set -euo pipefail
recipe=(--preset zoo --envs 1 --scenario square_1mm --action-map mixed --demonstrations 50 --dagger 5
    --dagger-stochastic --heuristic label_aligned=0.002 --log-std-init -3
    --reward speed_penalty=50 force_penalty=0.05 force_threshold=20 stop_reward=-10 --episodes 0)
full=models/pretrained/square-full/representation.pt
for job; do
    row=${job%-seed*} seed=${job##*-seed}
    case $row in
        full) rows=(--observation representation_located --representation $full) ;;
        no_vision | no_haptics | no_vision_no_haptics)
            rows=(--observation representation_located --representation results/ablation/cpu/$row/representation/located.pt) ;;
        locator) rows=(--observation located --representation $full) ;;  # no z: the located hole, velocity, F/T
        oracle) rows=(--observation state) ;;
        *) echo "$job: unknown row $row" >&2; exit 2 ;;
    esac
    out=results/safety/ablation/$job
    .venv/bin/vt-train-policy "${recipe[@]}" "${rows[@]}" --seed "$seed" --out "$out"
    for clearance in "" 1mm; do  # the scenario's 2 mm, then 1 mm
        [ -f "$out/policy.evaluation-mean-50${clearance:+-$clearance}-pooled.json" ] ||
            .venv/bin/vt-evaluate --policy "$out/policy.pt" --episodes 50 --seed 2000000 3000000 4000000 \
                ${clearance:+--clearance 0.001} --out "$out"
    done
done
