"""The `gaitpref` command line: one module per command, checking arguments before any work.
May import every package but `bench`."""
