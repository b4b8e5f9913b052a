# Lightning's logger of a run: its epochs' metrics go to the run's MLflow record in the store of
# tracking.* (svae_lab.callbacks.RunLogger; the training code gives it the record).
_target_: svae_lab.callbacks.RunLogger
