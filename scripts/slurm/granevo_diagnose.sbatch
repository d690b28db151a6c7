#!/bin/bash
# A granevo diagnosis (or compare / calibrate) as a Slurm batch job, in a resumable chain.
#
#   DATASET=my_lab_data OUT=$SCRATCH/diag ARGS="--seeds 4" sbatch scripts/slurm/granevo_diagnose.sbatch
#   SBATCH_SCRIPT=granevo_diagnose.sbatch ARGS="--seeds 4" scripts/slurm/submit_chain 3 my_lab_data $SCRATCH/diag
#   COMMAND=calibrate ARGS="--add friction" DATASET=... OUT=... sbatch scripts/slurm/granevo_diagnose.sbatch
#
# Rank 0 runs the diagnosis and schedules its LIGGGHTS runs; every other rank runs them, one at
# a time, each in its own worker process. A diagnosis submits whole stages (candidates x
# parameter values x experiments x seeds) at once, so ranks stay busy while a stage has more
# runs than ranks: `granevo diagnose ... --estimate` says how many a stage has. Every finished
# run is in $OUT/runs.jsonl the moment it ends, so a job stopped by its time limit, preempted
# or requeued loses none: the next job (granevo resume) re-runs nothing that finished and ends
# with the result an uninterrupted job would have given.
#SBATCH --job-name=granevo-diagnose
#SBATCH --ntasks=65
#SBATCH --cpus-per-task=1
#SBATCH --time=12:00:00
#SBATCH --requeue
#SBATCH --output=granevo-diagnose-%j.out
set -euo pipefail
DATASET=${DATASET:-${CONFIG:-}}   # submit_chain passes the dataset as CONFIG
DATASET=${DATASET:?set DATASET to the measurement dataset folder}
OUT=${OUT:?set OUT to the output folder}
COMMAND=${COMMAND:-diagnose}
GRANEVO=${GRANEVO:-granevo}
MPIRUN=${MPIRUN:-mpirun}   # Open MPI takes the node list from the Slurm allocation
case "$COMMAND" in
  compare) result=comparison.json ;;
  diagnose) result=diagnosis.json ;;
  calibrate) result=calibration.json ;;
  *) echo "COMMAND must be compare, diagnose or calibrate, got '$COMMAND'" >&2; exit 2 ;;
esac

if [[ -f "$OUT/$result" ]]; then
  echo "$COMMAND in $OUT is finished ($OUT/$result); nothing to do"
  exit 0
fi
if [[ -f "$OUT/command.json" ]]; then
  exec $MPIRUN "$GRANEVO" resume "$OUT" --quiet
else
  # shellcheck disable=SC2086  # ARGS holds several options
  exec $MPIRUN "$GRANEVO" "$COMMAND" "$DATASET" --out "$OUT" ${ARGS:-} --quiet
fi
