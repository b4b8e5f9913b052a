"""What every layer shares: the robot config, the model inputs' layout, the config loader and
its error, where the project's files are, and what every command does with bad input and with
its outputs (refused, or swapped in whole). Nothing here imports another svae_lab package."""
