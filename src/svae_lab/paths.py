"""Where the project's own files are: its root (the checkout or editable install) and `conf/`."""

from __future__ import annotations

from pathlib import Path

PROJECT_DIR = Path(__file__).resolve().parents[2]
"""The project's root, next to `src/`: `mlruns/` and `.cache/` are created here by default."""

CONF_DIR = PROJECT_DIR / "conf"
"""The Hydra config tree."""
