"""The build of quadfmu's own FMUs from src/, and the in-process runner of their laws."""
