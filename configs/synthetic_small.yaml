# The recipe of the shipped model: the `small` network on procedural creatures, one CPU process
# (fp32), checkpoints (last + best validation IoU) and a CSV log. The shipped model's network (256
# points, width 256) took about 2 hours on 2 cores; today's `small` takes a quarter of its step
# time (docs/learning_speed.md).
# Data: a dataset directory made once with
#   rig-data synth --out data/synthetic --num 2000 --seed 1 --shard-size 128
# Run:    rig-lightning fit --config configs/synthetic_small.yaml
# Resume: rig-lightning fit --config configs/synthetic_small.yaml --ckpt_path last
# Logs go to runs/synthetic_small/version_N/, checkpoints to runs/synthetic_small/checkpoints/.
seed_everything: 0
model: model/small.yaml
data:
  train: data/synthetic
  val: data/synthetic
  test: data/synthetic
  batch_size: 16
  num_workers: 1
  cache_mb: 3072  # decoded assets each worker keeps (the 1,796 training assets of data/synthetic take about 2 GB)
  batches_per_epoch: 250  # one validation (and checkpoint) every 250 steps
  pose_probability: 0.5
  max_angle: 45.0
trainer:
  accelerator: cpu
  devices: 1
  precision: 32-true
  max_steps: 6000  # the cosine schedule's length (~1.2 s per step for the shipped network on a Xeon)
  max_time: "00:02:15:00"  # a guard on a slower machine
  gradient_clip_val: 1.0
  log_every_n_steps: 25
  num_sanity_val_steps: 0
  default_root_dir: runs/synthetic_small
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args:
      save_dir: runs
      name: synthetic_small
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
    # last.ckpt after every validation, for --ckpt_path last (Lightning 2.6's save_last=True only
    # writes it when the monitored checkpoint is saved too, i.e. when IoU improved)
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        filename: last
        enable_version_counter: false
    - class_path: rig_lightning.callbacks.SkipReport  # data/{split}_{reason}: assets skipped
    # predict: per test asset <key>.glb and <key>_rig.txt, and predictions.json, in <default_root_dir>/predictions
    - class_path: rig_lightning.callbacks.RigWriter
    - class_path: lightning.pytorch.callbacks.EMAWeightAveraging
      init_args:
        decay: 0.995
        use_buffers: false  # the network's buffers are constants (the diffusion schedule): copied, not averaged
