# Real rigged assets converted with `rig-data convert ... --out data/converted`.
data:
  train: data/converted
  val: data/converted
  test: data/converted
  batch_size: 16
  num_workers: 2
  batches_per_epoch: 500
