# lightning.pytorch==2.6.6
seed_everything: 0
trainer:
  accelerator: cpu
  strategy: auto
  devices: 1
  num_nodes: 1
  precision: 32-true
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args:
      save_dir: runs/ablations
      name: no_normals
      version: null
      prefix: ''
      flush_logs_every_n_steps: 100
  callbacks:
  - class_path: rig_lightning.callbacks.PrintValidationMetrics
  - class_path: lightning.pytorch.callbacks.LearningRateMonitor
    init_args:
      logging_interval: step
      log_momentum: false
      log_weight_decay: false
  - class_path: lightning.pytorch.callbacks.ModelCheckpoint
    init_args:
      dirpath: null
      filename: best-{step}
      monitor: val/iou
      verbose: false
      save_last: null
      save_top_k: 1
      save_on_exception: false
      save_weights_only: false
      mode: max
      auto_insert_metric_name: true
      every_n_train_steps: null
      train_time_interval: null
      every_n_epochs: null
      save_on_train_epoch_end: null
      enable_version_counter: true
  - class_path: lightning.pytorch.callbacks.ModelCheckpoint
    init_args:
      dirpath: null
      filename: last
      monitor: null
      verbose: false
      save_last: null
      save_top_k: 1
      save_on_exception: false
      save_weights_only: false
      mode: min
      auto_insert_metric_name: true
      every_n_train_steps: null
      train_time_interval: null
      every_n_epochs: null
      save_on_train_epoch_end: null
      enable_version_counter: false
  - class_path: rig_lightning.data.datamodule.SkipReport
  - class_path: lightning.pytorch.callbacks.EMAWeightAveraging
    init_args:
      device: null
      use_buffers: true
      decay: 0.995
      update_every_n_steps: 1
      update_starting_at_step: null
      update_starting_at_epoch: null
      multi_avg_fn: null
  fast_dev_run: false
  max_epochs: null
  min_epochs: null
  max_steps: 1200
  min_steps: null
  max_time: null
  limit_train_batches: null
  limit_val_batches: null
  limit_test_batches: null
  limit_predict_batches: null
  overfit_batches: 0.0
  val_check_interval: null
  check_val_every_n_epoch: 1
  num_sanity_val_steps: 0
  log_every_n_steps: 25
  enable_checkpointing: null
  enable_progress_bar: false
  enable_model_summary: null
  accumulate_grad_batches: 1
  gradient_clip_val: 1.0
  gradient_clip_algorithm: null
  deterministic: null
  benchmark: null
  inference_mode: true
  use_distributed_sampler: true
  profiler: null
  detect_anomaly: false
  barebones: false
  plugins: null
  sync_batchnorm: false
  reload_dataloaders_every_n_epochs: 0
  default_root_dir: runs/ablations/no_normals
  enable_autolog_hparams: true
  model_registry: null
model:
  network:
    num_points: 256
    max_joints: 64
    use_normals: false
    width: 256
    depth: 4
    heads: 4
    mlp_hidden: 1024
    tokenizer_hidden: 128
    fourier_frequencies: 0
    fuse_hidden: 512
    pair_hidden: 64
    joint_head: diffusion
    head_width: 128
    head_depth: 3
    joint_scale: 4.0
    diffusion_steps: 1000
    sampling_steps: 50
    diffusion_batch_mul: 4
    diffusion_target: v
  lr: 0.001
  weight_decay: 0.05
  betas:
  - 0.9
  - 0.95
  warmup_steps: 100
  min_lr_ratio: 0.1
  generation_shapes: 16
  temperature: 1.0
  num_samples: 1
  picture_shapes: 3
data:
  train: data/synthetic
  val: data/synthetic
  test: data/synthetic
  train_weights: null
  batch_size: 16
  num_workers: 1
  batches_per_epoch: 250
  shuffle_buffer: 256
  pose_probability: 0.5
  max_angle: 45.0
  seed: 0
  resampled: true
optimizer: null
lr_scheduler: null
ckpt_path: null
weights_only: null
