"""``python -m studies.cli``: the ``sightline`` command."""

from studies.cli import main

raise SystemExit(main())
