"""The MLflow store: a run's lifecycle, params, metrics and artefacts (`store`), and runs left
RUNNING by a killed process closed as KILLED (`stale_runs`)."""
