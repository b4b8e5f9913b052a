"""Importers: other log layouts → run-log datasets (docs/how-to/import-logs.md).

    python -m svae_lab.data.importers authors SRC DEST [--robot terrasentia] [--overwrite]
    python -m svae_lab.data.importers rosbag BAG... DEST [--robot terrasentia] [--labels CSV]
    python -m svae_lab.data.importers --help          # the layouts, one subcommand each

A layout is one module here, listed in `IMPORTERS`, that defines `NAME` and `HELP` (the
subcommand and its one-line help), `add_arguments(parser)` (its source arguments; DEST,
`--robot` and `--overwrite` are added for every layout) and `run(args) -> Path`, which writes
through `writer.DatasetWriter`: every run is checked as the reader checks it, the dataset is
written into a temporary sibling and renamed into place, and a non-empty DEST is refused unless
`--overwrite`. Every `Path` the layout's arguments hold is a source: DEST may not be one, lie in
one or hold one (exit status 2, as for a non-empty DEST). Keep heavy or optional imports inside
`run`, so one layout's dependencies never stop another's subcommand. `writer` and `csv_lines`
(CSV files read line by line) are shared by the layouts, not layouts themselves.
"""

IMPORTERS = ("authors", "rosbag")
"""Modules of this package, each one subcommand of `python -m svae_lab.data.importers`."""
