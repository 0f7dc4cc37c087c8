"""The paper's studies: loops of master runs with parameter changes, one package or module
per CLI verb.

Each verb (:data:`VERBS`) has an options dataclass (its flags generated from it by
:mod:`orchestrator.study.verbs`), a ``run(options, stop=None)`` that does the work, and
``register(subparsers)``, which adds the verb's flags and its ``cmd_*(args, stop=None)``.
The CLI (:mod:`orchestrator.cli`) only parses and dispatches; it owns the signals and
hands its stop object down. The verb ``tune-baselines`` lives in ``tune_baselines``,
``export-ssp`` in ``export_ssp`` (a verb's ``-`` is a module's ``_``); ``build`` drives
:mod:`orchestrator.fmubuild` and ``info`` :mod:`orchestrator.cosim.info`.
"""

#: the packages (or modules) of the verbs, in the order ``quadfmu --help`` lists them
VERBS = ("build", "info", "simulate", "identify", "compare", "tune_baselines", "tune",
         "export_ssp", "regress", "reproduce", "fmus", "sweep")
