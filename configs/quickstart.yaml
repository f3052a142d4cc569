# The README's main job: the `small` network on data/quickstart (made by `rig-data synth`),
# at most 10 minutes on 2 CPU cores, a line of validation metrics after every validation.
seed_everything: 0
model: model/small.yaml
data:
  train: data/quickstart
  val: data/quickstart
  test: data/quickstart
  batch_size: 16
  num_workers: 1
  cache_mb: 3072  # decoded assets each worker keeps (the 545 training assets of data/quickstart take about 0.6 GB)
  batches_per_epoch: 250
  pose_probability: 0.5
  max_angle: 45.0
trainer:
  accelerator: cpu
  devices: 1
  precision: 32-true
  max_epochs: -1
  max_time: "00:00:10:00"
  gradient_clip_val: 1.0
  log_every_n_steps: 25
  num_sanity_val_steps: 0
  default_root_dir: runs/quickstart
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args:
      save_dir: runs
      name: quickstart
  callbacks:
    - class_path: rig_lightning.callbacks.PrintValidationMetrics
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
    # predict: per test asset <key>.glb and <key>_rig.txt, and predictions.json, in <default_root_dir>/predictions
    - class_path: rig_lightning.callbacks.RigWriter
    - class_path: lightning.pytorch.callbacks.EMAWeightAveraging
      init_args:
        decay: 0.995
        use_buffers: false  # the network's buffers are constants (the diffusion schedule): copied, not averaged
