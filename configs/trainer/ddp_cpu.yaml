# Two CPU processes with DDP on gloo (as in the tests); on SLURM use ntasks-per-node=2.
trainer:
  accelerator: cpu
  devices: 2
  strategy: ddp
  precision: 32-true
  gradient_clip_val: 1.0
