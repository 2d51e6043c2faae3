"""Subcommands beyond render and rays, registered with `cli.command`."""
