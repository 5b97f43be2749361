"""Procedural training data: low-poly indoor rooms and outdoor streets, ray-cast with open3d.

* :mod:`~regtr_core.training.synthetic.primitives` — numpy triangle primitives and a mesh builder;
* :mod:`~regtr_core.training.synthetic.scenes` — ``make_indoor_scene`` / ``make_outdoor_scene`` -> :class:`Scene`;
* :mod:`~regtr_core.training.synthetic.sensors` — ``DepthCamera``, ``SpinningLidar`` (points in the sensor frame);
* :mod:`~regtr_core.training.synthetic.trajectories` — camera viewpoints in rooms, a smooth drive down a street;
* :mod:`~regtr_core.training.synthetic.pairs` — ``make_pair`` (controlled overlap) and ``make_sequence``;

The fixture bags are written by :mod:`regtr_ros.make_fixtures` (``python -m regtr_ros.make_fixtures --out bags/``).

The torch dataset with per-split seed ranges is :class:`regtr_core.training.datasets.synthetic.SyntheticPairs`.
"""
