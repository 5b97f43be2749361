"""Evaluation: metrics (RRE / RTE, the 3DMatch criterion, KITTI drift, ATE / RPE), the paper's protocols on the
authors' data layouts and the baseline methods that are compared with REGTR."""
