# The data module (svae_lab.data.datamodule.FieldDataModule).
# A run-log directory (docs/how-to/formats.md#run-logs); null uses the simulated default benchmark, generated and
# cached on first use.
defaults:
  - base_data   # the schema (svae_lab.core.config): keys and types checked when composed
  - _self_

_target_: svae_lab.data.datamodule.FieldDataModule  # given the robot, the resolved path and the seed
path: null
simulator: default        # conf/simulate/<name>.yaml, used when path is null
cache_dir: null           # null: $SVAE_LAB_CACHE or .cache/datasets in the project
split_seed: 0             # run split and under-sampling; fixed so that seeds vary only weights
test_fraction: 0.2        # share of steps in the test runs (every class present)
# Share of steps in validation runs (curves, select_metric, model.calibrate=temperature); 0, as
# in the paper's 80 / 20 split: every run that is not a test run trains, and no validation runs
val_fraction: 0.0
batch_size: 64
eval_batch_size: 1024
# Per class name {keep, copies}; null uses the robot config's `balance` (paper §4.2).
balance: null
augmentation: fresh       # fresh: new noise every epoch | fixed: the authors' fixed copies | none
range_noise: 0.1          # copies: ranges × (1 + 0.1 ε)
sector_noise: 0.4         # copies: sector features × (1 + 0.4 ε)
# x_l's sector features, two readings of the paper (docs/concepts.md#x_l-two-readings-of-the-paper):
#   mean (default): the paper's text, eq. 6: [v_left, v_right, mean clipped distance per sector]
#   authors_flags:  the authors' code: [25 cm clearance flag per sector, v_left, v_right]
sector_features: mean
# x_l standardised with training-set statistics (saved with the model); false: as read, as in the
# authors' code (their flags 0/1 and wheel speeds in m/s enter the classifier unscaled)
standardize_x_l: true
# Which steps a class with keep < 1 keeps: stride (default; every k-th in order, k = 1 / keep:
# the authors' `count % 7 == 0`; the paper says only "under-sampling") | random (drawn with
# split_seed)
undersampling: stride
# Where the scans live while training (docs/how-to/season-scale.md#datasets-larger-than-memory):
# the batches are the same.
#   memory: every run read into float32 arrays (fastest while they fit)
#   mmap:   an Arrow IPC cache of the run logs, written once beside them (cache/), memory-mapped;
#           only per-step x_l and labels in memory, each batch's scans gathered by index
#   auto:   mmap when the scans as float32 pass mmap_threshold_gb (TerraSentia: ≈ 250 000 steps)
storage: auto
mmap_threshold_gb: 1.0
