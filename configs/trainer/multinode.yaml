# Several nodes of 8 GPUs under SLURM (sbatch --nodes=N --ntasks-per-node=8 --gpus-per-node=8).
trainer:
  accelerator: gpu
  devices: 8
  num_nodes: 2
  strategy: ddp
  precision: bf16-mixed
  gradient_clip_val: 1.0
