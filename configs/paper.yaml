# The paper's recipe on GPUs: the `paper` network (12 layers, width 1024, 1024 points, 64 joints),
# 8 GPUs per node with DDP and bf16-mixed, real rigged assets with online pose augmentation
# (random joint rotations up to 45 degrees), 16 shapes per GPU (128 per step on one node).
# Data: `rig-data convert RIGNET_AND_OBJAVERSE_FILES... --out data/converted`.
# One node:     sbatch --ntasks-per-node=8 --gpus-per-node=8 slurm/train.sbatch configs/paper.yaml
# Several:      sbatch --nodes=4 --ntasks-per-node=8 --gpus-per-node=8 slurm/train.sbatch configs/paper.yaml
# Without SLURM: rig-lightning fit --config configs/paper.yaml
# The paper does not give its optimizer settings; these are RigLightningModule's defaults
# (AdamW 3e-4, betas 0.9/0.95, weight decay 0.05 on matrices, warmup, cosine decay to 10%).
# Ablations of the paper (add one to the command line):
#   --model.network.joint_head=l2        deterministic L2 joint regression instead of diffusion
#   --model.network.use_normals=false    points without normals
#   --data.pose_probability=0            no pose augmentation
seed_everything: 0
model: model/paper.yaml
data:
  train: data/converted
  val: data/converted
  test: data/converted
  batch_size: 16
  num_workers: 6
  batches_per_epoch: 1000  # per GPU; one validation (and checkpoint) every 1000 steps
  pose_probability: 0.5
  max_angle: 45.0
trainer:
  accelerator: gpu
  devices: 8
  num_nodes: 1
  strategy: ddp
  precision: bf16-mixed
  max_steps: 200000
  gradient_clip_val: 1.0
  log_every_n_steps: 50
  default_root_dir: runs/paper
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args:
      save_dir: runs
      name: paper
  callbacks:
    - class_path: rig_lightning.callbacks.PrintValidationMetrics
    - class_path: lightning.pytorch.callbacks.LearningRateMonitor
      init_args:
        logging_interval: step
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint  # the best validation IoU
      init_args:
        monitor: val/iou
        mode: max
        filename: "best-{step}"
    # last.ckpt after every validation, for --ckpt_path last (Lightning 2.6's save_last=True only
    # writes it when the monitored checkpoint is saved too, i.e. when IoU improved)
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        filename: last
        enable_version_counter: false
    - class_path: rig_lightning.callbacks.SkipReport  # data/{split}_{reason}: assets skipped
    # predict: per test asset <key>.glb and <key>_rig.txt, and predictions.json, in <default_root_dir>/predictions
    - class_path: rig_lightning.callbacks.RigWriter
    - class_path: lightning.pytorch.callbacks.EMAWeightAveraging
      init_args:
        decay: 0.9999
        use_buffers: false  # the network's buffers are constants (the diffusion schedule): copied, not averaged
