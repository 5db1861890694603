"""``python -m ehafdd``."""

from .cli import main

raise SystemExit(main())
