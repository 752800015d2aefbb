"""Running a training job: the Trainer, its callbacks and the run directory."""
