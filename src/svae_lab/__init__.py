"""svae_lab: multi-modal failure identification on field robots (SVAE, CoRL 2020) and baselines."""
