# What a run does besides fitting and testing (svae_lab.training.callbacks): Lightning callbacks, called in
# this order; an entry set to null is left out (e.g. callbacks.progress_lines=null). Their values
# come from the keys that say what a run computes (select_metric, evaluation, model.calibrate) and
# how it is tracked (tracking.*): set those, not these.
best_weights:
  _target_: svae_lab.training.callbacks.BestWeights     # with a monitor, the best validation epoch is tested
  monitor: ${select_metric}
progress_bar:
  _target_: svae_lab.training.callbacks.ThrottledProgressBar  # none with trainer.enable_progress_bar=false
  interval_s: 0.1         # least time between two redraws of the training bar
run_scores:
  _target_: svae_lab.training.callbacks.RunScores       # the scores beyond the paper (how-to/evaluation.md)
  settings: ${evaluation}
  calibrate: ${oc.select:model.calibrate,none}
  write_files: ${tracking.log_artifacts}      # the PR curve and reliability bins, for the artefacts
run_recorder:
  _target_: svae_lab.training.callbacks.RunRecorder     # the run's metrics, config, artefacts; then FINISHED
  log_artifacts: ${tracking.log_artifacts}
  figures: ${tracking.log_figures}
progress_lines:
  _target_: svae_lab.training.callbacks.ProgressLines   # a line as a run starts, is skipped, ends (after run_recorder)
