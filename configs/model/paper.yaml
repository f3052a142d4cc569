# The `paper` preset of RigAnythingConfig (tests/test_configs.py keeps the two equal).
network:
  num_points: 1024
  max_joints: 64
  use_normals: true
  width: 1024
  depth: 12
  heads: 16
  mlp_hidden: 4096
  tokenizer_hidden: 512
  fourier_frequencies: 0
  fuse_hidden: 2048
  pair_hidden: 1024
  joint_head: diffusion
  head_width: 256
  head_depth: 3
  joint_scale: 4.0
  diffusion_steps: 1000
  sampling_steps: 50
  diffusion_batch_mul: 4
  diffusion_target: eps
  joint_pointer: false
  prefix_noise: 0.0
