"""``python -m twin`` runs the command-line interface."""

from twin.cli import main

raise SystemExit(main())
