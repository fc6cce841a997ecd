"""Subcommands of the ``roloma`` CLI, one module each (discovered automatically)."""
