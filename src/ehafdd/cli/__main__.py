"""``python -m ehafdd.cli``."""

from . import main

raise SystemExit(main())
