"""Shared FMI plumbing bundled into every quadfmu FMU (ports, base slave, bundle guard)."""
