# The long CPU campaign of the model that ships: the `small` network on 20,000 procedural
# creatures (rig-data synth --out data/synthetic --num 20000 --seed 1 --shard-size 256), one CPU
# process (fp32), trained in stretches that each resume the last one's checkpoint. The rate
# stays at its peak after warmup (no step budget: the campaign goes on while validation
# improves), so a stretch resumes on the same schedule. The larger candidate swaps the network:
# --model configs/model/base.yaml. Validation: the first 128 validation shapes (8 batches), all
# rigged by generation, best of 4 skeletons as `rig` keeps.
#   python benchmarks/learning_curve.py run --out results/campaign/small.csv --minutes 120 \
#     --every 1500 -- --config configs/campaign.yaml --model.generation_shapes=128
#   ... the next stretch: the same line with --minutes <whole budget> --resume runs/campaign/checkpoints/last.ckpt
seed_everything: 0
model: model/small.yaml
data:
  train: data/synthetic
  val: data/synthetic
  test: data/synthetic
  batch_size: 16
  num_workers: 1
  cache_mb: 6144  # a quarter of the 19,000 training assets (about 1.1 MB each): memory on 24 GB
  batches_per_epoch: 500
  pose_probability: 0.5
  max_angle: 45.0
trainer:
  accelerator: cpu
  devices: 1
  precision: 32-true
  max_epochs: -1
  max_steps: -1
  gradient_clip_val: 1.0
  log_every_n_steps: 50
  num_sanity_val_steps: 0
  limit_val_batches: 8
  default_root_dir: runs/campaign
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args:
      save_dir: runs
      name: campaign
  callbacks:
    - class_path: rig_lightning.callbacks.PrintValidationMetrics
    - class_path: lightning.pytorch.callbacks.LearningRateMonitor
      init_args:
        logging_interval: step
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint  # the best validation IoU
      init_args:
        monitor: val/iou
        mode: max
        filename: "best-{step}"
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint  # last.ckpt at every validation
      init_args:
        filename: last
        enable_version_counter: false
    - class_path: rig_lightning.callbacks.SkipReport
    - class_path: lightning.pytorch.callbacks.EMAWeightAveraging
      init_args:
        decay: 0.995
        use_buffers: false  # the network's buffers are constants (the diffusion schedule): copied, not averaged
