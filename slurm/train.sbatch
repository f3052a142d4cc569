#!/bin/bash
# Train rig_lightning under SLURM:
#   sbatch [sbatch options] slurm/train.sbatch CONFIG [CLI overrides ...]
# One task per device: --ntasks-per-node must equal the devices per node; the trainer's devices
# and num_nodes are taken from the allocation, so the same file runs on a GPU node
# (sbatch --ntasks-per-node=8 --gpus-per-node=8 ...), on several nodes (--nodes=4) and on a
# CPU-only cluster (sbatch --ntasks-per-node=2 ... CONFIG --trainer.accelerator=cpu).
# Preemption: SLURM sends SIGUSR1 90 s before the end; Lightning saves hpc_ckpt_N.ckpt in the
# run's default_root_dir and requeues the job, and the requeued job resumes from it.
#SBATCH --job-name=rig_lightning
#SBATCH --nodes=1
#SBATCH --ntasks-per-node=8
#SBATCH --signal=SIGUSR1@90
#SBATCH --requeue
#SBATCH --open-mode=append
#SBATCH --output=slurm-%x-%j.out
set -euo pipefail
if [ $# -lt 1 ]; then
  echo "usage: sbatch [sbatch options] slurm/train.sbatch CONFIG [CLI overrides ...]" >&2
  exit 2
fi
config=$1
shift
echo "job ${SLURM_JOB_ID} (restart ${SLURM_RESTART_COUNT:-0}) on ${SLURM_JOB_NODELIST}: ${SLURM_NNODES} nodes x ${SLURM_NTASKS_PER_NODE} tasks"
srun "${PYTHON:-python}" -m rig_lightning fit --config "$config" \
  --trainer.num_nodes="${SLURM_NNODES}" --trainer.devices="${SLURM_NTASKS_PER_NODE}" "$@"
