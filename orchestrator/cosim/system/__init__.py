"""The system room: what an assembly is, how it is read, checked and written.

It knows FMUs only through their model descriptions (nothing here instantiates or steps
one), and nothing of quadrotors. The arrows run down this list; none runs back.

- :mod:`.errors`: :class:`~.errors.AssemblyError` and the closest-name suggestion.
- :mod:`.lookup`: where a component's FMU file is found, and which build it comes from.
- :mod:`.model`: ``Assembly``, ``Component``, ``Connection``, ``Link``, ``Experiment``, the
  ``with_*`` variants and the checks of their fields.
- :mod:`.graph`: direct feedthrough between components: algebraic loops, propagation order.
- :mod:`.start_values`: start values against the FMU (settable, typed, in range, arrays).
- :mod:`.checks`: ``check_assembly`` -> ``CheckedAssembly``, what the master runs; the time
  grid.
- :mod:`.toml_reader` / :mod:`.toml_writer`: the TOML assembly format, read and written.
- :mod:`.units`: unit names as SI base-unit exponents (SSP's ``ssc:Unit``).
- :mod:`.ssp_format`: the SSP 1.0 vocabulary the reader and the writer share.
- :mod:`.ssp_cache`: archives extracted once into a cache keyed by content, kept bounded.
- :mod:`.ssp_reader` / :mod:`.ssp_writer`: SSP 1.0 archives, read (ours or another tool's)
  and written (docs/ssp.md).
- :mod:`.load`: ``load_assembly``, the reader chosen by the file's suffix.
"""
