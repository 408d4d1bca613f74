#!/usr/bin/env bash
# The rest of issue 5's pre-registered matrix, in the order the protocol and its amendments
# give (docs/results/locomotion_protocol.md; docs/locomotion.md, "Workers sharing one queue").
#
# Start it once per core, from the repository root; the copies share the work:
#
#   setsid nohup benchmarks/locomotion_queue.sh > runs/logs/queue_a.log 2>&1 < /dev/null &
#   setsid nohup benchmarks/locomotion_queue.sh > runs/logs/queue_b.log 2>&1 < /dev/null &
#
# Each step is one `gfnn locomotion experiment` with --skip-busy (a job another copy trains, or a
# setting it evaluates, is left to it) and --skip-recorded (runs the committed ledger holds are
# not trained again; a bake of a seed whose model is on another machine is skipped). Every job
# resumes from its checkpoint, so a killed queue is restarted with the same command. Then
# `gfnn locomotion report --root runs/locomotion` (Table 4-1 on a quiet CPU) writes the results.
# `DRY=1 benchmarks/locomotion_queue.sh` prints what is left, job by job, and starts nothing.
set -u
cd "$(dirname "$0")/.."
ROOT=${ROOT:-runs/locomotion}
BIN=${BIN:-.venv/bin/gfnn}
# (the trainer keeps freed memory in the heap itself: TrainConfig.retain_memory, gfnn.train.memory)
step() {  # datasets entries seeds
    echo "== $(date -u +%FT%TZ) $1 $2 seeds $3"
    "$BIN" locomotion experiment --root "$ROOT" --threads 1 --skip-busy --skip-recorded ${DRY:+--dry-run} \
        --datasets "$1" --entries "$2" --seeds "$3" || echo "!! step failed (rc $?): $1 $2 $3"
}
DERIVED=gfnn_linear_3,gfnn_linear_5,gfnn_linear_7,gfnn_linear_9,gfnn_linear_11
# 1. the headline pair to three seeds on both datasets (with the cubic's bakes and pruned twin),
#    and the L2 entries (amendment 2026-12-14 03:20: dog seed 0 first, then MANN, then synthetic).
#    The synthetic seed-2 pair first, one per copy, then the cubic's bakes: a bake needs its source
#    model on this machine, and runs/ did not survive into session 11 (every model trained before
#    it is gone), so a seed's derived entries are made in the session that trains its cubic.
step synthetic gfnn_cubic_3x3 2
step synthetic mann8 2
step synthetic $DERIVED,gfnn_cubic_3x3_pruned 2
step dog gfnn_cubic_3x3_l2x100 0
step dog mann8_l2x100 0
# the grid-smoothness entry (amendment 2026-12-20 08:39): dog seed 0 first, then synthetic
step dog gfnn_cubic_3x3_smooth 0
step synthetic gfnn_cubic_3x3_l2x100 0
# the stronger smoothness entry (amendment 2026-12-20 11:34): dog seed 0 after the L2 entries'
step dog gfnn_cubic_3x3_smooth1e4 0
step synthetic mann8_l2x100 0
# 2. seeds 3-5 of the headline pair (claim c needs six), the pruned twin on the same seeds;
#    after seed 4, the Table 4-2 rows without any run (amendment 2026-12-21 05:55): claim (d)'s
#    pair, then MANN 9, seed 0 on dog then synthetic, then their seeds 1-2 on dog
for s in 3 4; do
    step dog gfnn_cubic_3x3,gfnn_cubic_3x3_pruned $s
    step dog mann8 $s
done
for ds in dog synthetic; do
    step $ds gfnn_cubic_3x3_norestruct 0
    step $ds mann8_restruct 0
done
for ds in dog synthetic; do
    step $ds mann9 0
    step $ds mann9_restruct 0
done
for s in 1 2; do
    step dog gfnn_cubic_3x3_norestruct,mann8_restruct,mann9,mann9_restruct $s
done
step dog gfnn_cubic_3x3,gfnn_cubic_3x3_pruned 5
step dog mann8 5
# 3. the L2 and smoothness entries' second and third seeds
step synthetic gfnn_cubic_3x3_smooth,gfnn_cubic_3x3_smooth1e4 0
for s in 1 2; do
    step dog gfnn_cubic_3x3_l2x100,mann8_l2x100,gfnn_cubic_3x3_smooth,gfnn_cubic_3x3_smooth1e4 $s
    step synthetic gfnn_cubic_3x3_l2x100,mann8_l2x100,gfnn_cubic_3x3_smooth,gfnn_cubic_3x3_smooth1e4 $s
done
for s in 3 4 5; do
    step synthetic gfnn_cubic_3x3,gfnn_cubic_3x3_pruned $s
    step synthetic mann8 $s
done
# 4. everything else, seed by seed in the protocol's entry order (norestruct, fit, envelope,
#    mirrored, restructured MANN 8, MANN 9, restructured MANN 9, ...)
step synthetic,dog "" ""
echo "== $(date -u +%FT%TZ) queue done"
