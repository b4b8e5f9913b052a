"""The five failure-identification methods of the paper (DESIGN.md §2) as LightningModules."""
