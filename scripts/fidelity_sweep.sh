#!/usr/bin/env bash
# The 10k-step fidelity sweep of RESULTS.md ("Evaluative feedback at 10,000 steps"), resumable:
# finished runs are known from results/evaluative/<task>/runs/*.json (committed with their
# gzipped per-step logs), so a rerun on any machine starts only the unfinished ones.
#   bash scripts/fidelity_sweep.sh [TASK ...]      (default: all three tasks)
# Runs niced (19) with WORKERS processes (default 1). The synthetic human is the authors' rule
# (raw Eq. 1, sampled a*), as in the runs RESULTS.md compares with. Reward per success: 2.5 on
# Reaching and 25 on Placing (the units of the authors' plotting files, not the 100 their
# learners were paid: scripts/authors_sweep.sh runs that); Lunar-Lander's is gymnasium's own.
set -euo pipefail
cd "$(dirname "$0")/.."
export MUJOCO_GL="${MUJOCO_GL:-egl}" PYOPENGL_PLATFORM="${PYOPENGL_PLATFORM:-egl}"
DG="${DG:-.venv/bin/dualguide}"
WORKERS="${WORKERS:-1}"
declare -A PAPER_RATE=([reaching-sim]=ef-1.6 [placing-sim]=ef-8.4 [lunar-lander]=ef-6.2)
declare -A SCALE=([reaching-sim]="--reward-scale 2.5" [placing-sim]="--reward-scale 25" [lunar-lander]="")
tasks=("$@")
[ ${#tasks[@]} -eq 0 ] && tasks=(lunar-lander reaching-sim placing-sim)
for task in "${tasks[@]}"; do
  nice -n 19 "$DG" simulate --task "$task" \
    --algo "dref,ef-100,ef-50,ef-25,ef-match,${PAPER_RATE[$task]},sac" \
    --seeds 5 --steps 10000 --preset "$task-10k" --out results/evaluative \
    --workers "$WORKERS" --eval-episodes 10 --oracle-rule authors ${SCALE[$task]}
done
