# One CPU process, fp32.
trainer:
  accelerator: cpu
  devices: 1
  precision: 32-true
  gradient_clip_val: 1.0
