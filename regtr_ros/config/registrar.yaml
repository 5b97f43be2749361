# Parameters of the regtr_ros `registrar` node, with their defaults (docs/NODE.md).
# Use: ros2 run regtr_ros registrar --ros-args --params-file config/registrar.yaml
registrar:
  ros__parameters:
    # checkpoint file (.pth, ours or official layout); empty = the bundled weights (regtr_core/weights/default.pth) (static)
    checkpoint: ""
    # model config: preset name ('3dmatch', 'modelnet') or an authors' yaml path; empty = the checkpoint's own (static)
    config: ""
    # torch device [auto, cpu, cuda] (static)
    device: "auto"
    # torch CPU threads (0 = torch default) [0 .. 256] (static)
    num_threads: 0
    # pair: register source/points -> target/points; odometry: chain scans of points [pair, odometry] (static)
    mode: "pair"
    # pair mode: max stamp difference (s) of a source/target pair [0 .. 3600] (static)
    sync_slop: 0.05
    # pair mode: unmatched messages kept per input [1 .. 10000] (static)
    sync_queue_size: 10
    # input QoS: best_effort (SensorDataQoS) or reliable (depth 10) [best_effort, reliable] (static)
    qos_reliability: "best_effort"
    # subsample clouds with more points to this many (0 = never) [0 .. 2.14748e+09]
    max_points: 20000
    # subsampling above max_points [random, voxel]
    subsample: "random"
    # input voxel size given to the registrar (0 = its own choice) [0 .. 1e+06]
    voxel_size: 0.0
    # ICP refinement of the network's pose: auto (as the checkpoint says; on for the bundled model), on or off [auto, on, off]
    refine: "auto"
    # clouds with fewer finite points are rejected as invalid [1 .. 2.14748e+09]
    min_points: 16
    # reject results with a lower confidence (docs/COVARIANCE.md) [0 .. 1]
    min_confidence: 0.3
    # reject results with fewer confident keypoints [0 .. 2.14748e+09]
    min_inlier_keypoints: 5
    # draw correspondence lines of keypoints with a higher overlap [0 .. 1]
    marker_min_overlap: 0.5
    # odometry mode: fixed frame of ~/odometry, ~/path and tf (static)
    odom_frame: "odom"
    # odometry mode: child frame; empty = the first cloud's frame (static)
    base_frame: ""
    # odometry mode: broadcast odom -> base on /tf (needs tf2_ros) (static)
    publish_tf: true
    # odometry: new keyframe after this translation (0 with the rotation threshold 0 = every scan) [0 .. 1e+06] (static)
    keyframe_min_translation: 0.0
    # odometry: new keyframe after this rotation (degrees) [0 .. 180] (static)
    keyframe_min_rotation_deg: 0.0
    # odometry: pose reported for a rejected scan: hold (last pose) or constant_velocity (prediction) [hold, constant_velocity] (static)
    odometry_fallback: "hold"
    # odometry: also refine the constant-velocity prediction of each scan's motion and keep the better-fitting pose (none = the network's pose only) [constant_velocity, none] (static)
    odometry_prior: "constant_velocity"
