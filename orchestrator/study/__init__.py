"""The paper's studies: loops of master runs with parameter changes.

Each module that offers a CLI verb defines ``register(subparsers)``; the CLI
collects them from :data:`VERBS`.
"""

#: experiment modules with a CLI verb, in the order ``quadfmu --help`` lists them
VERBS = ("identify", "compare", "tune_baselines", "sarsa", "export_ssp", "regress", "reproduce",
         "packaged")
