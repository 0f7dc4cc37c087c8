"""The fmpy master, the build, the experiments and the CLI of quadfmu."""
