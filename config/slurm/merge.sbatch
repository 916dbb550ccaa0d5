#!/bin/bash
# The merge of a sweep.sbatch array, run after it (docs/sim-and-sweeps.md):
#
#   sbatch --dependency=afterok:$jid config/slurm/merge.sbatch /shared/study
#
# Joins OUT/shard-* into OUT/merged (or the second argument): sweep.csv, sweep.json, sweep.md and
# the maps, byte for byte those of the one-machine run. A shard missing, twice, or of another sweep
# or build fails the job (exit 2) with its name in the log.
#SBATCH --job-name=ftc-sweep-merge
#SBATCH --cpus-per-task=1
#SBATCH --output=ftc-sweep-merge-%j.out
set -euo pipefail
out=${1:?usage: sbatch merge.sbatch OUT [MERGED]}
exec "${FTCCTL:-ftcctl}" sweep merge "$out"/shard-* --out "${2:-$out/merged}"
