#!/bin/bash
# One shard of an `ftcctl sweep` per array task; merge.sbatch joins them (docs/sim-and-sweeps.md).
#
#   jid=$(sbatch --parsable --array=1-4 --cpus-per-task=2 config/slurm/sweep.sbatch /shared/study \
#           --config /shared/ftc/config/paper-sim.toml --spec /shared/ftc/config/sweeps/paper-joint2.toml)
#   sbatch --dependency=afterok:$jid config/slurm/merge.sbatch /shared/study
#
# OUT, the first argument, is a folder every node sees: task I writes shard I of N to OUT/shard-I.
# The rest are the sweep's own flags (--config, --spec, --controller, --joint, --rho, --f-nm, …),
# the same in every task. N is the array's last index (an array 1-N); a task submitted on its own
# (`--array=3`) needs FTC_SHARDS=N. --cpus-per-task becomes the shard's --jobs. FTCCTL names the
# binary (default: ftcctl on PATH). A requeued task finds its journal and runs only what is
# missing; a task whose shard is complete exits at once.
#SBATCH --job-name=ftc-sweep
#SBATCH --cpus-per-task=1
#SBATCH --requeue
#SBATCH --open-mode=append
#SBATCH --output=ftc-sweep-%A_%a.out
set -euo pipefail
out=${1:?usage: sbatch --array=1-N sweep.sbatch OUT SWEEP-FLAGS...}
shift
: "${SLURM_ARRAY_TASK_ID:?run it as an array job: sbatch --array=1-N sweep.sbatch OUT ...}"
shards=${FTC_SHARDS:-${SLURM_ARRAY_TASK_MAX}}
mkdir -p "$out"
echo "ftc-sweep: task ${SLURM_ARRAY_TASK_ID} of ${shards} on $(hostname -s), attempt $((${SLURM_RESTART_COUNT:-0} + 1))"
exec "${FTCCTL:-ftcctl}" sweep "$@" --shard "${SLURM_ARRAY_TASK_ID}/${shards}" \
    --jobs "${SLURM_CPUS_PER_TASK:-1}" --out "${out}/shard-${SLURM_ARRAY_TASK_ID}"
