# Arguments of lightning.Trainer (max_epochs is the training budget; see the model's planned_epochs).
_target_: lightning.pytorch.Trainer
max_epochs: 30
accelerator: cpu          # auto: a GPU where there is one
devices: 1
precision: 32-true
num_sanity_val_steps: 0
log_every_n_steps: 1    # the methods log epoch means only; nothing is logged per step
enable_model_summary: false
enable_checkpointing: false # the selection keeps its weights in memory (callbacks.best_weights)
enable_progress_bar: true
deterministic: false
limit_train_batches: null # null: all; an int or fraction for quick checks
limit_val_batches: null
