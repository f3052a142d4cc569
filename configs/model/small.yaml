# The `small` preset of RigAnythingConfig (tests/test_configs.py keeps the two equal).
network:
  num_points: 256
  max_joints: 64
  use_normals: true
  width: 256
  depth: 4
  heads: 4
  mlp_hidden: 1024
  tokenizer_hidden: 128
  fuse_hidden: 512
  pair_hidden: 256
  joint_head: diffusion
  head_width: 256
  head_depth: 3
  joint_scale: 4.0
  diffusion_steps: 1000
  sampling_steps: 50
  diffusion_batch_mul: 8
