"""The field simulator (docs/simulator.md): a seeded 2-D robot under a crop canopy that writes run
logs.

python -m svae_lab.simulate --preview          # the default benchmark and its preview figure
"""
