# What a run does besides fitting and testing (svae_lab.callbacks): Lightning callbacks, called in
# this order; an entry set to null is left out (e.g. callbacks.progress_lines=null). Their values
# come from the keys that say what a run computes (select_metric, evaluation, model.calibrate) and
# how it is tracked (tracking.*): set those, not these.
best_weights:             # with select_metric, the weights of the best validation epoch are tested
  _target_: svae_lab.callbacks.BestWeights
  monitor: ${select_metric}
progress_bar:             # a single run's bar; none with trainer.enable_progress_bar=false
  _target_: svae_lab.callbacks.ThrottledProgressBar
  interval_s: 0.1         # least time between two redraws of the training bar
run_scores:               # the test's scores beyond the paper (docs/how-to/evaluation.md)
  _target_: svae_lab.callbacks.RunScores
  settings: ${evaluation}
  calibrate: ${oc.select:model.calibrate,none}
  write_files: ${tracking.log_artifacts}
run_recorder:             # the run's metrics, config and artefacts logged to MLflow, then FINISHED
  _target_: svae_lab.callbacks.RunRecorder
  log_artifacts: ${tracking.log_artifacts}
  figures: ${tracking.log_figures}
progress_lines:           # "[svae_lab] svae seed=3: …" when a run starts, is skipped and ends
  _target_: svae_lab.callbacks.ProgressLines
