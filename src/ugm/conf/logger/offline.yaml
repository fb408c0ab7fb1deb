# Loggers, under the run directory: wandb (offline by default, never asks for a login) and CSV.
wandb:
  mode: offline           # online to sync, disabled to skip
  project: ugm
csv: true
