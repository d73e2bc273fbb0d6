"""The `virgort` command line."""
