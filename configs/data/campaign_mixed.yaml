# The campaign's training data from its third stretch on (results/campaign/README.md), layered
# onto configs/campaign.yaml: the 20,000 creatures of seed 1, 10,000 of the more varied generator
# (rig-data synth --out data/synthetic_v2 --num 10000 --seed 2 --shard-size 256) and the real
# rigged assets of installed packages (rig-data packages --out data/real: the train side of a
# split by package). Validation stays on seed 1's validation shapes, so the curve goes on.
data:
  train: [data/synthetic, data/synthetic_v2, data/real]
  train_weights: [0.5, 0.4, 0.1]  # a real asset comes about 40 times as often as one of seed 1
