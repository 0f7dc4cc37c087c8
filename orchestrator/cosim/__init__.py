"""A generic FMI 2.0 co-simulation core: it runs anybody's FMUs and knows nothing of
quadrotors; it imports nothing of the studies, the build or the CLI. Its rooms (after
libcosim's split of slave, algorithm, observer and execution):

- :mod:`.description`: an FMU file read without running it (model description,
  archive limits, extraction, pythonfmu's workarounds);
- :mod:`.instance`: one live FMU instance, its typed ports and its prepared hot-loop
  calls; :mod:`.status`: the fmi2Status enum and log messages;
- :mod:`.registry`: the only process-wide state (log trampoline, caches, extracted
  folders), each entry documented;
- :mod:`.system`: the assembly (model, TOML and SSP readers and writers, checks, graph,
  units, load by suffix);
- :mod:`.algorithm`: the exchange buffer, the start, Gauss-Seidel and Jacobi as plans,
  the one step loop;
- :mod:`.observers`: the record buffer (and its memory checks), the progress bar;
- :mod:`.execution`: ``execute``, its outcome, errors and stop flag;
- :mod:`.master`: the user API facade (``run``, ``prepare``, ``RunOptions`` and the
  names above); :mod:`.record`: record files (CSV, NPZ); :mod:`.files`: atomic writes
  and output locks; :mod:`.info`: ``quadfmu info``'s description of an FMU.

The contract (timing, record rows) is stated in docs/cosim.md.
"""
