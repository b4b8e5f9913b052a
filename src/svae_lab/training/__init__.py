"""One run trained and tested as its config says (`python -m svae_lab.train`), and a sweep of
them: the objects built from the config, its checks, model selection, the run's artefacts, the
sweep's parent run and progress lines."""
