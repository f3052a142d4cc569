#!/bin/bash
# Train rig_lightning under SLURM (docs/slurm.md):
#   sbatch [sbatch options] slurm/train.sbatch CONFIG [CLI overrides ...]
# One task per device: the trainer's devices and num_nodes are set from the allocation
# (--ntasks-per-node and --nodes), so the sbatch options pick the machine:
#   one node, 8 GPUs:  sbatch --gres=gpu:8 --ntasks-per-node=8 slurm/train.sbatch configs/paper.yaml
#   4 nodes x 8 GPUs:  sbatch --nodes=4 --gres=gpu:8 --ntasks-per-node=8 slurm/train.sbatch configs/paper.yaml
#   CPU-only nodes:    sbatch --ntasks-per-node=2 --cpus-per-task=1 slurm/train.sbatch CONFIG \
#                        --trainer.accelerator=cpu --trainer.strategy=ddp --trainer.precision=32-true
# Preemption: SLURM sends SIGUSR1 to the tasks 90 s before the time limit (or on
# `scancel --signal=USR1 JOBID`); after the current step (or validation batch) every rank saves
# hpc_ckpt_N.ckpt into the run folder, rank 0 requeues the job, and the requeued job (same job id,
# hence same run folder) resumes from it (rig_lightning/preemption.py).
# Environment: RUN_DIR (default runs/slurm/JOBNAME-JOBID) is the trainer's default_root_dir;
# PYTHON (default python) is the interpreter srun starts.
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
# Lightning's SLURMEnvironment takes one task per device on every node
if [ "${SLURM_NTASKS}" -ne $((SLURM_NNODES * SLURM_NTASKS_PER_NODE)) ]; then
  echo "train.sbatch: ${SLURM_NTASKS} tasks on ${SLURM_NNODES} nodes is not ${SLURM_NTASKS_PER_NODE} per node;" \
    "give --ntasks-per-node (not --ntasks)" >&2
  exit 2
fi
# An array task's checkpoints must not meet its siblings'; a requeued job keeps its id.
run_id=${SLURM_ARRAY_JOB_ID:+${SLURM_ARRAY_JOB_ID}_${SLURM_ARRAY_TASK_ID}}
run_dir=${RUN_DIR:-runs/slurm/${SLURM_JOB_NAME}-${run_id:-${SLURM_JOB_ID}}}
if [ -n "${SLURM_CPUS_PER_TASK:-}" ]; then
  export OMP_NUM_THREADS=${SLURM_CPUS_PER_TASK}  # torch would otherwise start a thread per core in each task
fi
echo "job ${SLURM_JOB_ID} (restart ${SLURM_RESTART_COUNT:-0}) on ${SLURM_JOB_NODELIST}:" \
  "${SLURM_NNODES} nodes x ${SLURM_NTASKS_PER_NODE} tasks, run folder ${run_dir}"
resume=()
if [ "${SLURM_RESTART_COUNT:-0}" -gt 0 ]; then
  # a requeued job goes on from its own newest checkpoint, even if the submission named a
  # --ckpt_path: the preemption checkpoint, or last.ckpt when requeued without one (a node failure)
  newest=$(ls -t "${run_dir}"/hpc_ckpt_*.ckpt "${run_dir}/checkpoints/last.ckpt" 2>/dev/null | head -n 1 || true)
  if [ -n "${newest}" ]; then
    resume=(--ckpt_path="${newest}")
  fi
fi
# Ours come last: SLURMEnvironment needs the allocation's values, whatever the configs say.
srun --kill-on-bad-exit=1 "${PYTHON:-python}" -m rig_lightning fit --config "$config" "$@" \
  --trainer.num_nodes="${SLURM_NNODES}" --trainer.devices="${SLURM_NTASKS_PER_NODE}" \
  --trainer.default_root_dir="${run_dir}" "${resume[@]}"
