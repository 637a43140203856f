"""``python -m sightline.studies.cli``: the ``sightline`` command."""

from sightline.studies.cli import main

raise SystemExit(main())
