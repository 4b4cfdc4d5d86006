"""Subcommands of `hopleg` that belong to the drop simulator."""
