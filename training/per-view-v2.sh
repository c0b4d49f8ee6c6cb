#!/usr/bin/env bash
# The per-view SAC and RL-TEE-style baselines on anatomy version 2, at the shipped CRL+BA
# model's budget: its 3 M environment steps and 93 750 learner updates, split over the four
# standard views (750 000 steps and 23 437 updates per view and kind), with the same patients,
# patient window, episode length, replay, learning-rate decay (from 2/3 of the run to 0.1) and
# checkpoint averaging (the last sixth of the run). Runs one after another; run it again to
# continue: a run with a checkpoint resumes from it (exactly, while its replay-<steps>.bin is
# there; else with --refill-replay), a finished one (its metrics reach the last step) is not
# trained again. Then average each run's snapshots into results/per-view/<kind>-<view>.teemodel
# (research models: not committed, results/README.md); a view and kind whose model is there is
# done (delete the model to train it again).
#   usage: training/per-view-v2.sh [tee-cli]   (from the repository root)
set -euo pipefail
cli=${1:-./build/app/tee-cli}
steps=750000
# A run's last logged environment step (0 before its first log). A run stopped by Ctrl-C exits 0
# too: it is finished only when its metrics reach the last step.
logged_steps() {
  local last
  last=$(grep -o '"env_steps":[0-9]*' "$1/metrics.jsonl" 2>/dev/null | tail -1 | cut -d: -f2) || true
  echo "${last:-0}"
}
for kind in sac rl-tee; do
  for view in me_4ch me_2ch me_lax me_av_sax; do
    run=runs/$kind-$view-v2
    if [[ -f results/per-view/$kind-$view.teemodel ]]; then continue; fi
    if [[ -f training/$kind-$view-v2/checkpoint.teemodel && ! -f $run/checkpoint.teemodel ]]; then
      mkdir -p runs && cp -r training/$kind-$view-v2 runs/
    fi
    if (( $(logged_steps "$run") < steps )); then
      if [[ -f $run/checkpoint.teemodel ]]; then
        if compgen -G "$run/replay-*.bin" > /dev/null; then
          "$cli" train --resume "$run"
        else
          "$cli" train --resume "$run" --refill-replay
        fi
      else
        "$cli" train --out "$run" --preset "$kind" --view "$view" --envs 8 --episode-length 64 \
          --patient-window 32 --rotate-every 2000 --updates-per-step 0.03125 --steps $steps \
          --learning-starts 2000 --replay 100000 --checkpoint-every 50000 --log-every 10000 \
          --snapshot-every 12500 --snapshot-from 625000 --lr-decay-from 500000 --lr-final 0.1
      fi
      (( $(logged_steps "$run") >= steps )) || { echo "$run stopped before its end; run this script again to continue" >&2; exit 1; }
    fi
    "$cli" average --out "results/per-view/$kind-$view.teemodel" --described-by "$run/model.teemodel" "$run"/snapshots/model-*.teemodel
  done
done
