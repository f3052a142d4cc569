# One GPU with bf16 mixed precision.
trainer:
  accelerator: gpu
  devices: 1
  precision: bf16-mixed
  gradient_clip_val: 1.0
