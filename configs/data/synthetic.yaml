# Synthetic shards from `rig-data synth --out data/synthetic ...` (a dataset directory).
data:
  train: data/synthetic
  val: data/synthetic
  test: data/synthetic
  batch_size: 16
  num_workers: 1
  cache_mb: 3072  # decoded assets each worker keeps (2,000 synthetic assets take about 2 GB)
  batches_per_epoch: 500
  pose_probability: 0.5
  max_angle: 45.0
