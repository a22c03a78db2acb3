"""`python -m marl.cli ...` is the `marl` command."""

from marl.cli import main

raise SystemExit(main())
