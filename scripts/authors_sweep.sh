#!/usr/bin/env bash
# The 10k-step sweep on the authors' task rules (RESULTS.md "Evaluative feedback on the
# authors' rules"), resumable: finished runs are known from
# results/evaluative/authors-rules/<task>/runs/*.json (committed with their gzipped per-step
# logs), so a rerun on any machine starts only the unfinished ones.
#   bash scripts/authors_sweep.sh [TASK ...]   (default: reaching-sim placing-sim lunar-lander,
#                                               then the exact-teacher control on Reaching)
# Reaching-Sim and Placing-Sim: --task-rules authors, 100 per success (--reward-scale authors),
# the oracle trained the authors' way (learners/evaluative/oracles/<task>.authors.zip, accepted
# by `dualguide oracle-check`); Placing also on the authors' 36-cell scene graph. Lunar-Lander
# is gymnasium's task with its shipped oracle. The synthetic human is the authors' rule (raw
# Eq. 1, sampled a*). Nets, learning rate, k, c and lambda: Table 4 (Lunar-Lander [64, 64]);
# the authors' training settings (tau 0.01, learning_starts 0, 1 gradient step, batch 512).
# Runs niced (NICE, default 19) with WORKERS processes (default 1).
set -euo pipefail
cd "$(dirname "$0")/.."
export MUJOCO_GL="${MUJOCO_GL:-egl}" PYOPENGL_PLATFORM="${PYOPENGL_PLATFORM:-egl}"
DG="${DG:-.venv/bin/dualguide}"
WORKERS="${WORKERS:-1}"
NICE="${NICE:-19}"
SEEDS="${SEEDS:-5}"  # a smaller count first gives every condition its first seeds early
OUT=results/evaluative/authors-rules
declare -A PAPER_RATE=([reaching-sim]=ef-1.6 [placing-sim]=ef-8.4 [lunar-lander]=ef-6.2)
declare -A EXTRA=([reaching-sim]=",sac-10" [placing-sim]="" [lunar-lander]="")
declare -A RULES=(
  [reaching-sim]="--task-rules authors --reward-scale authors"
  [placing-sim]="--task-rules authors --reward-scale authors --scene-graph authors"
  [lunar-lander]=""
)
tasks=("$@")
[ ${#tasks[@]} -eq 0 ] && tasks=(reaching-sim placing-sim lunar-lander exact)
for task in "${tasks[@]}"; do
  if [ "$task" = exact ]; then
    # the positive control: Reaching's exact optimal Q as the synthetic human
    nice -n "$NICE" "$DG" simulate --task reaching-sim --algo dref,ef-100 --seeds "$SEEDS" --steps 10000 \
      --preset reaching-sim-10k --out "$OUT-exact" --workers "$WORKERS" --eval-episodes 10 \
      --oracle-rule authors --teacher exact ${RULES[reaching-sim]}
    continue
  fi
  nice -n "$NICE" "$DG" simulate --task "$task" \
    --algo "dref,ef-100,ef-50,ef-25,ef-match,${PAPER_RATE[$task]},sac${EXTRA[$task]}" \
    --seeds "$SEEDS" --steps 10000 --preset "$task-10k" --out "$OUT" \
    --workers "$WORKERS" --eval-episodes 10 --oracle-rule authors ${RULES[$task]}
done
