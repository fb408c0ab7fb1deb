# Loggers: wandb in offline mode and CSV, under the run directory (arrive with the learning issue).
{}
