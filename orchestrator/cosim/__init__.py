"""A generic FMI 2.0 co-simulation core: FMU instances, assemblies (TOML, SSP), the
fixed-step master and its record. It knows nothing of quadrotors."""
