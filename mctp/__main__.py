"""``python -m mctp``: the ``mctp`` command."""

from mctp.cli import main

raise SystemExit(main())
