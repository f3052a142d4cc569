# All GPUs of one node with DDP (NCCL) and bf16; under SLURM, ntasks-per-node must equal devices.
trainer:
  accelerator: gpu
  devices: 8
  strategy: ddp
  precision: bf16-mixed
  gradient_clip_val: 1.0
