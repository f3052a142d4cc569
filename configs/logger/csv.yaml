# CSV metrics under runs/<name>/version_N (the default).
trainer:
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args:
      save_dir: runs
      name: rig_lightning
