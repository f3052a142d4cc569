# Synthetic shards from `rig-data synth --out data/synthetic ...` (a dataset directory).
data:
  train: data/synthetic
  val: data/synthetic
  test: data/synthetic
  batch_size: 16
  num_workers: 1
  batches_per_epoch: 500
  pose_probability: 0.5
  max_angle: 45.0
