"""Inference: the REGTR network and its registration (:class:`~regtr_core.inference.registrar.Registrar`, ICP polish,
free space, confidence), the pair-mode acceptance rule, both odometry methods and the :class:`Pipeline` that the node,
replay, evaluation and benchmarks run (docs/DESIGN.md has the layout)."""
