# MLflow tracking (docs/architecture.md#tracking).
defaults:
  - base_tracking # the schema (svae_lab.core.config): keys and types checked when composed
  - _self_

tracking_uri: null        # null: $MLFLOW_TRACKING_URI, else sqlite:///<project>/mlruns/mlflow.db
experiment_name: svae_lab
artifact_location: null   # null: <project>/mlruns/artifacts for the default store
log_artifacts: true       # figures, confusion matrices, timeline and checkpoint
log_figures: true         # the PNG figures among them (false: the data and the model only, and
                          # the report shows no reconstructions or latent grid of the sweep)
logger:                   # Lightning's logger of a training run
  _target_: svae_lab.training.callbacks.RunLogger  # epochs' metrics to the run's MLflow record
