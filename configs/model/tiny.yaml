# The `tiny` preset of RigAnythingConfig (tests/test_configs.py keeps the two equal).
network:
  num_points: 64
  max_joints: 64
  use_normals: true
  width: 64
  depth: 2
  heads: 2
  mlp_hidden: 128
  tokenizer_hidden: 32
  fourier_frequencies: 0
  fuse_hidden: 64
  pair_hidden: 64
  joint_head: diffusion
  head_width: 64
  head_depth: 2
  joint_scale: 4.0
  diffusion_steps: 1000
  sampling_steps: 50
  diffusion_batch_mul: 4
  diffusion_target: eps
  joint_pointer: false
  prefix_noise: 0.0
