# Synthetic and converted real data mixed 1:1 for training; validation on the real assets.
data:
  train: [data/synthetic, data/converted]
  train_weights: [0.5, 0.5]
  val: data/converted
  test: data/converted
  batch_size: 16
  num_workers: 2
  batches_per_epoch: 500
