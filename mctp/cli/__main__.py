"""``python -m mctp.cli``."""

from mctp.cli import main

raise SystemExit(main())
