"""Allow ``python -m hinfwalk``."""

from hinfwalk.cli import main

raise SystemExit(main())
