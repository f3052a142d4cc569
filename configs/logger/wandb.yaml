# Weights & Biases. Without an API key, run with WANDB_MODE=offline (or disabled).
# Under SLURM the run id is the job id, so a requeued job resumes the same W&B run.
trainer:
  logger:
    class_path: lightning.pytorch.loggers.WandbLogger
    init_args:
      project: rig_lightning
      save_dir: runs
      id: ${oc.env:SLURM_JOB_ID,null}
      resume: allow
