# The campaign's training data from its fourth stretch on (results/campaign/README.md), layered
# onto configs/campaign.yaml: configs/data/campaign_mixed.yaml's three sets, the real one built
# with the [assimp] and [blender] extras installed (`rig-data packages --out data/real` then reads
# OpenClonk's OGRE meshes and the Assimp test models too: 113 training assets instead of 85,
# docs/converting.md) and weighted up, since the model rigged real test meshes with 45-52 joints
# where their riggers used 7-18. Validation stays on seed 1's validation shapes, so the curve goes on.
data:
  train: [data/synthetic, data/synthetic_v2, data/real]
  train_weights: [0.4, 0.35, 0.25]  # a real asset comes about 100 times as often as one of seed 1
