# The `small` preset of RigAnythingConfig (tests/test_configs.py keeps the two equal).
network:
  num_points: 128  # and width 128: a quarter of the step time of 256 (docs/learning_speed.md)
  max_joints: 64
  use_normals: true
  width: 128
  depth: 4
  heads: 4
  mlp_hidden: 512
  tokenizer_hidden: 128
  fourier_frequencies: 0
  fuse_hidden: 256
  pair_hidden: 64
  joint_head: diffusion
  head_width: 128
  head_depth: 3
  joint_scale: 16.0  # the joint pointer's offsets (~0.03 metric) then have about unit scale
  diffusion_steps: 1000
  sampling_steps: 20
  diffusion_batch_mul: 4
  diffusion_target: v
  joint_pointer: true  # choose an input point (or the end), then the joint's offset from it
  prefix_noise: 0.01  # training only: noise on the joints the skeleton tokens see (docs/learning_speed.md)
lr: 1.0e-3  # the small network trains faster at 1e-3 than at 3e-4 (docs/learning_speed.md)
# validation's generation: the diffusion noise at 0.2, the joint pointer's choice at 0.6
# (docs/learning_speed.md)
temperature: 0.2
pointer_temperature: 0.6
# the best of 4 skeletons by their score (the pointer's and the parents' log-probabilities), as
# `rig` keeps by default (docs/learning_speed.md)
num_samples: 4
