#!/usr/bin/env bash
# Judge a candidate tracking policy on the CPU before it is shipped, with the
# figures every shipped policy is compared on (docs/MEASUREMENTS.md,
# "Tracking evaluation, every policy" and "Tempo"):
#   bash experiments/gpu/judge_candidate.sh POLICY.msgpack OUTDIR [SEEDS]
# 1. the tracking evaluation on MuJoCo C, train and held-out splits, 300 frames;
# 2. the tempo test: the same at 0.8x and 1.25x (physics.evaluate --speed);
# 3. the capture on the 8 held-out bank clips, full mode, MuJoCo C, one run per
#    seed (default 0 1 2 3), which evaluate's JSONs compare seed by seed;
# 4. the demo clip, with and without make demo's --calib, one run per seed,
#    from the detections in demo_out/detections.npz (make demo writes them); CALIB_SEEDS (default
#    none) adds seeds of the calibrated run alone: one policy's demo sliding spreads 21-34 mm over
#    seeds, so 4 seeds tell a 10 % difference only roughly (docs/MEASUREMENTS.md, "The discount A/B").
#    runs/ is git-ignored and goes with a new checkout, so judge the shipped policy on the machine first
#    (SKIP_TRACKING=1 when only the capture side is wanted; its tracking files are in experiments/results): compare_judged
#    on two such folders compares the seeds both hold; judged_table gives folders whose baseline
#    holds other seeds a table of their own;
# 5. the tracking of 1. with the push recipe's shoves (physics.evaluate --push 0.0333,
#    0.2-0.6 m/s): whether a policy recovers from being knocked off its reference
#    (the 330.1 M policy: training clips 88.3 -> 58.4 frames; docs/MEASUREMENTS.md, "Pushes").
# 6. the policy started every 30 frames of every clip (experiments.failure_points, MuJoCo C, clean,
#    150 frames from each start, 1-2 min): 116 held-out starts instead of 8 clips, so
#    `python -m experiments.failure_points --compare SHIPPED/failure_points.json OUTDIR/failure_points.json`
#    tells policies apart that the 1 / 8 of 1. cannot (the 379.0 M policy held its held-out starts 1.10x
#    as long as the 330.1 M one, longer on 66 and shorter on 33, sign test p = 0.001;
#    docs/MEASUREMENTS.md, "Where in a clip the policy loses it").
# SKIP_TRACKING=1 leaves out 1., 2., 5. and 6. (they do not depend on the capture's settings): the
# capture side alone, for re-judging candidates after a capture default changed (2026-12-24,
# the depth filter: docs/MEASUREMENTS.md, "The hard-clip arm, re-judged with the depth filter").
# Each step writes its JSON into OUTDIR. Run the shipped policy through the
# same script on the same machine for the other side of the A/B (results move
# across CPUs: docs/MEASUREMENTS.md, "make demo on another CPU"), then
#   python -m experiments.compare_judged runs/judge_shipped OUTDIR --names shipped,candidate --out JSON
# prints B / A for every figure (capture and demo seed by seed).
# The shipped side need not be re-run for every candidate on the same VM: its
# figures reproduced to every digit kept (2026-12-22, 07:22 and 11:59 UTC, 2-core CPU;
# and on another VM on 2026-12-23), so one shipped folder served the two arms of GPU
# rounds 11 and 12 (B / A: compare_judged on the two candidates' folders).
# All of it takes about 16 min a policy on the 2-core CPU (2026-12-23).
# Checked on the shipped policy with seed 0 (2026-12-22, 2-core CPU, 11 min).
set -eu
P=$1
OUT=$2
SEEDS=${3:-0 1 2 3}
export XLA_FLAGS=${XLA_FLAGS:---xla_cpu_enable_concurrency_optimized_scheduler=false} PYTHONUNBUFFERED=1
PY=${PY:-python}
mkdir -p "$OUT"
for V in $([ -n "${SKIP_TRACKING:-}" ] || echo 1 0.8 1.25); do
  echo "== tracking, MuJoCo C, speed $V ($(date -u +%H:%M:%S))"
  $PY -m mjxmocap.physics.evaluate --policy "$P" --splits train,heldout --max-frames 300 --physics mujoco_c \
    --speed $V --out "$OUT/policy_eval_mujoco_c_speed$V.json" | tail -4
done
for S in $SEEDS; do
  echo "== capture, seed $S ($(date -u +%H:%M:%S))"
  $PY -m mjxmocap.evaluate --modes full --seed $S --physics mujoco_c --policy "$P" --out "$OUT/capture_s$S.json" | grep -E "^full"
done
# calib_run SEED: make demo's calibrated capture of the demo clip into $OUT/calib_sSEED
calib_run() {
  $PY -m mjxmocap.infer --video assets/video/sports2d_demo.mp4 --calib assets/video/sports2d_demo_calib.toml \
    --out "$OUT/calib_s$1" --seed $1 --policy "$P" --reuse-detections --no-render --no-overlay --quiet
}
if [ -f demo_out/detections.npz ]; then
  for S in $SEEDS; do
    echo "== demo clip, seed $S ($(date -u +%H:%M:%S))"
    for D in demo calib; do mkdir -p "$OUT/${D}_s$S"; cp demo_out/detections.npz "$OUT/${D}_s$S/"; done
    $PY -m mjxmocap.infer --video assets/video/sports2d_demo.mp4 --out "$OUT/demo_s$S" --seed $S --policy "$P" \
      --reuse-detections --no-render --no-overlay --quiet
    calib_run $S
  done
  for S in ${CALIB_SEEDS:-}; do
    echo "== demo clip with --calib, seed $S ($(date -u +%H:%M:%S))"
    mkdir -p "$OUT/calib_s$S"; cp demo_out/detections.npz "$OUT/calib_s$S/"
    calib_run $S
  done
else
  echo "(no demo_out/detections.npz: run make demo once for the demo-clip rows)"
fi
if [ -z "${SKIP_TRACKING:-}" ]; then
  echo "== tracking with shoves, MuJoCo C ($(date -u +%H:%M:%S))"
  $PY -m mjxmocap.physics.evaluate --policy "$P" --splits train,heldout --max-frames 300 --physics mujoco_c \
    --push 0.0333 --push-speed 0.2,0.6 --out "$OUT/policy_eval_mujoco_c_push.json" | tail -4
  echo "== failure points, MuJoCo C ($(date -u +%H:%M:%S))"
  $PY -m experiments.failure_points --policy "$P" --no-plot --out "$OUT/failure_points.json" | grep -E "starts"
fi
echo "done ($(date -u +%H:%M:%S))"
