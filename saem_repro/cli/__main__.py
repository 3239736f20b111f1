"""``python -m saem_repro.cli``: the same command line as ``saem-repro``."""

from saem_repro.cli import main

raise SystemExit(main())
