# The campaign's training data from its fourth stretch on (results/campaign/README.md), layered
# onto configs/campaign.yaml: configs/data/campaign_mixed.yaml's three sets with the real rigged
# assets weighted up, since the model rigged real test meshes with 45-52 joints where their riggers
# used 7-18 (docs/RESULTS.md). Validation stays on seed 1's validation shapes, so the curve goes on.
data:
  train: [data/synthetic, data/synthetic_v2, data/real]
  train_weights: [0.4, 0.35, 0.25]  # a real asset comes about 140 times as often as one of seed 1
