"""Where the project's own files are: the Hydra config tree inside the package, and the root.

The config tree (`svae_lab/conf/`) is package data, so an installed wheel finds it as a
checkout does. The root is the checkout (or editable install) that holds `pyproject.toml`
beside `src/`; an installed package has none and works in the current directory.
"""

from __future__ import annotations

from pathlib import Path

_PACKAGE = Path(__file__).resolve().parents[1]  # svae_lab/
CONF_DIR = _PACKAGE / "conf"
"""The Hydra config tree."""

_CHECKOUT = _PACKAGE.parents[1]
PROJECT_DIR = _CHECKOUT if (_CHECKOUT / "pyproject.toml").is_file() else Path.cwd()
"""Where `mlruns/` and `.cache/` are created by default: the checkout's root, else the
current directory."""
