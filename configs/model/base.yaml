# The `base` preset of RigAnythingConfig (tests/test_configs.py keeps the two equal).
network:
  num_points: 256
  max_joints: 64
  use_normals: true
  width: 256
  depth: 6
  heads: 8
  mlp_hidden: 1024
  tokenizer_hidden: 256
  fourier_frequencies: 0
  fuse_hidden: 512
  pair_hidden: 64
  joint_head: diffusion
  head_width: 128
  head_depth: 3
  joint_scale: 16.0
  diffusion_steps: 1000
  sampling_steps: 20
  diffusion_batch_mul: 4
  diffusion_target: v
  joint_pointer: true
  prefix_noise: 0.01
lr: 1.0e-3  # as `small`
# validation's generation as `small`: noise 0.2, pointer 0.6, the best of 4 skeletons
temperature: 0.2
pointer_temperature: 0.6
num_samples: 4
