"""Training: the ``hexdoor train`` command (:mod:`train.cli`), the trainer and residual policies."""
