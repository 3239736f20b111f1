"""``python -m saem_repro`` is the same as the ``saem-repro`` console script."""

from saem_repro.cli import main

raise SystemExit(main())
