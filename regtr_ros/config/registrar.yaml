# Parameters of the regtr_ros `registrar` node, with their defaults (docs/NODE.md).
# Use: ros2 run regtr_ros registrar --ros-args --params-file config/registrar.yaml
registrar:
  ros__parameters:
    # checkpoint file (.pth, ours or official layout); empty = the bundled weights of 'profile' (static)
    checkpoint: ""
    # bundled model when 'checkpoint' is empty: lidar (regtr_core/weights/lidar.pth), rgbd (regtr_core/weights/rgbd.pth) or auto (picked per pair from the clouds' extent and density, docs/DESIGN.md; lidar in odometry mode) [auto, lidar, rgbd] (static)
    profile: "auto"
    # model config: preset name ('3dmatch', 'modelnet') or an authors' yaml path; empty = the checkpoint's own (static)
    config: ""
    # torch device [auto, cpu, cuda] (static)
    device: "auto"
    # torch CPU threads (0 = torch default) [0 .. 256] (static)
    num_threads: 0
    # pair: register source/points -> target/points; odometry: chain scans of points [pair, odometry] (static)
    mode: "pair"
    # ICP refinement of the network's pose: auto (as the checkpoint says; on for the bundled model), on or off [auto, on, off]
    refine: "auto"
    input:
      # pair mode: max stamp difference (s) of a source/target pair [0 .. 3600] (static)
      sync_slop: 0.05
      # pair mode: unmatched messages kept per input [1 .. 10000] (static)
      sync_queue_size: 10
      # input QoS: auto (reliable while every publisher of the topic is reliable, else best effort, as ros2 bag record adapts; docs/NODE.md, Large clouds over DDS), best_effort (SensorDataQoS) or reliable (depth 10) [auto, best_effort, reliable] (static)
      qos_reliability: "auto"
      # warn (log and /diagnostics) when an input topic has publishers but no message arrived for this many seconds (0 = never) [0 .. 3600] (static)
      silence_warning: 5.0
      # subsample clouds with more points to this many (0 = never) [0 .. 2.14748e+09]
      max_points: 20000
      # subsampling above input.max_points [random, voxel]
      subsample: "random"
      # input voxel size given to the registrar (0 = automatic: its own choice) [0 .. 1e+06]
      voxel_size: 0.0
      # each cloud is in its sensor's frame, sensor at the origin, so the ICP polish may use the free space each sensor saw (false for clouds in a map frame; then also set acceptance.max_free_space_violation to 0 = off)
      sensor_frames: true
      # clouds with fewer finite points are rejected as invalid [1 .. 2.14748e+09]
      min_points: 16
    acceptance:
      # reject results whose ICP polish lands a smaller fraction of the source within its last gate of the target; -1 = the model's calibrated value, 0 = off (docs/ACCEPTANCE.md) [-1 .. 1]
      min_fitness: -1.0
      # reject results whose ICP inliers' RMS distance exceeds this fraction of the gate; -1 = the model's calibrated value, 0 = off (docs/ACCEPTANCE.md) [-1 .. 1]
      max_inlier_rms: -1.0
      # reject results that put a larger fraction of either cloud into the other sensor's observed free space (clouds in their sensor frames; off for clouds that are not, with input.sensor_frames false); -1 = the model's calibrated value, 0 = off (docs/ACCEPTANCE.md) [-1 .. 1]
      max_free_space_violation: -1.0
      # reject results whose matched surfaces leave a direction the clouds can slide along (smallest / largest eigenvalue of the inliers' normal scatter below this); -1 = the model's calibrated value, 0 = off (docs/ACCEPTANCE.md) [-1 .. 1]
      min_translation_conditioning: -1.0
      # acceptance.min_fitness for results the ICP polish converged to from both of its per-direction seeds (the smaller of the two applies); -1 = the model's calibrated value, 0 = off (docs/ACCEPTANCE.md) [-1 .. 1]
      agreed_min_fitness: -1.0
      # acceptance.min_translation_conditioning for results the ICP polish converged to from both of its per-direction seeds (the smaller of the two applies); -1 = the model's calibrated value, 0 = off (docs/ACCEPTANCE.md) [-1 .. 1]
      agreed_min_translation_conditioning: -1.0
      # pair mode: a result refused for its fitness or conditioning alone, whose ICP inliers' RMS is at most this fraction of the gate, is registered the other way round too and published when that registration confirms the pose; -1 = the model's calibrated value, 0 = off (docs/ACCEPTANCE.md) [-1 .. 1]
      confirmed_max_inlier_rms: -1.0
      # pair mode, searched poses (search.*): reject results whose search score (the fit of the source's points off the ground less the free-space term) is less than this above that of the best pose the search ended at elsewhere (a repeating street); -1 = the model's calibrated value, 0 = off (docs/ACCEPTANCE.md) [-1 .. 1]
      min_rival_margin: -1.0
      # reject results with a lower network confidence (docs/COVARIANCE.md; 0 = off) [0 .. 1]
      min_confidence: 0.0
      # reject results with fewer confident keypoints (0 = off) [0 .. 2.14748e+09]
      min_inlier_keypoints: 0
    fallback:
      # pair mode and the odometry's global recovery: a pose the acceptance rule refuses is replaced by this classical registration's when the rule accepts that one, from FPFH matches guided by the network's overlap: fpfh_sc2 (second-order spatial compatibility; ~1.5 s per refused pair on 2 cores), fpfh_ransac (RANSAC; ~1 s) or none (docs/ACCEPTANCE.md) [fpfh_sc2, fpfh_ransac, none]
      method: "fpfh_sc2"
      # pair mode and the odometry's global recovery: RANSAC hypotheses of the fpfh_ransac fallback at most [1 .. 2.14748e+09]
      max_iterations: 200000
      # pair mode and the odometry's global recovery: the fallback matches only points whose nearest network keypoint has at least this predicted overlap (0 = off: every point) [0 .. 1]
      min_overlap: 0.3
      # pair mode: the fallback runs only for pairs whose target cloud is at most this wide (robust extent, m; 0 = any size); the default keeps it to indoor / RGB-D clouds, where it was validated (on LiDAR sweeps FPFH + RANSAC settles near identity); the odometry's global recovery ignores it, its local map checks the pose again [0 .. 1e+06]
      max_extent: 12.0
      # pair mode, RGB-D pairs (the profile rule): a pose the acceptance rule refuses is first registered again by the network with its input voxel times this (0.8: a finer input scale), before the classical fallback, and replaced when the rule accepts that pose (~0.3 s per refused pair; 0 = off; docs/ACCEPTANCE.md) [0 .. 10]
      rescale_factor: 0.8
      # pair mode, RGB-D pairs (the profile rule) in their sensors' frames (input.sensor_frames) still refused after the classical fallback: the network registers the source turned about its camera's vertical axis (y in an optical frame, else z) by +-this and +-2x this, and a pose the rule accepts replaces the refused one when a second registration confirms it (~0.8 s per refused pair; 0 = off; docs/ACCEPTANCE.md) [0 .. 85]
      turn_deg: 60.0
      # pair mode, RGB-D pairs (the profile rule) still refused after the turned registrations: FPFH + RANSAC with this many hypotheses (4000000: the fpfh_ransac baseline's budget), every point matched, decided like the fallback's pose (pose_source fpfh_ransac+exhaustive; 1-30 s per refused pair on 2 cores; 0 = off; docs/ACCEPTANCE.md) [0 .. 2.14748e+09]
      exhaustive_iterations: 0
    search:
      # pair mode, outdoor-size pairs (target wider than search.min_extent): the network registers the source turned to this many headings about its z axis, and the polish searches around each pose along the target's x and y axes and diagonals; the best-scoring pose wins (LiDAR sweeps far apart and at any yaw; ~1.5 s per pair on 2 cores; 1 = off; docs/ACCEPTANCE.md) [1 .. 36]
      headings: 4
      # pair mode: the search runs for pairs whose target cloud is wider than this (robust extent, m) [0 .. 1e+06]
      min_extent: 12.0
    output:
      # draw correspondence lines of keypoints with a higher overlap [0 .. 1]
      marker_min_overlap: 0.5
    frames:
      # odometry mode: fixed frame of ~/odometry, ~/path and tf (static)
      odom: "odom"
      # odometry mode: child frame of ~/odometry and tf, the robot base (REP 105: base_link); empty = the sensor frame (static)
      base: ""
      # odometry mode: frame of the clouds (empty = the first cloud's header frame); with frames.base set, frames.base -> frames.sensor (frames.base_to_sensor) is broadcast on /tf_static (static)
      sensor: ""
      # odometry mode: static pose of the sensor in frames.base as [x, y, z, qx, qy, qz, qw] (T_base_sensor); the odometry published is of the base (static)
      base_to_sensor: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
      # odometry mode: broadcast odom -> base on /tf (needs tf2_ros) (static)
      publish_tf: true
    odometry:
      # odometry: new keyframe after this translation (0 with the rotation threshold 0 = every scan) [0 .. 1e+06] (static)
      keyframe_min_translation: 0.0
      # odometry: new keyframe after this rotation (degrees) [0 .. 180] (static)
      keyframe_min_rotation_deg: 0.0
      # odometry: pose reported for a rejected scan: constant_velocity (the motion model's prediction) or hold (last pose); either way with an inflated covariance [hold, constant_velocity] (static)
      fallback: "constant_velocity"
      # odometry: also refine the constant-velocity prediction of each scan's motion and keep the better-fitting pose (none = the network's pose only) [constant_velocity, none] (static)
      prior: "constant_velocity"
      # odometry: local_map (each scan tracked on a local map, the network where tracking fails) or scan_to_scan (the network on every scan) [local_map, scan_to_scan] (static)
      method: "local_map"
      # odometry local_map: registration voxel (0 = automatic: the first scan's 99th-percentile range / 50) [0 .. 1e+06] (static)
      tracking_voxel_size: 0.0
      # odometry local_map: accept a step only when at least this fraction of the scan's registration points lies within one voxel of the map (docs/ODOMETRY.md) [0 .. 1]
      min_tracking_fitness: 0.5
      # odometry local_map: ... and at least this fraction of the median fitness of the last 20 accepted steps [0 .. 1]
      tracking_fitness_ratio: 0.85
      # odometry local_map: after this many rejected scans in a row the local map restarts at the predicted pose (0 = never) [0 .. 2.14748e+09]
      relocalize_after: 5
      # odometry local_map: a scan neither tracking nor the network's rescue can place (a jump: sweeps missing, a kidnap) is registered against the reference scan without a prior (the pair pipeline: network, acceptance rule, fallback.*) and relocalises the odometry when the local map's fitness gate accepts that pose too; seconds per such scan (docs/ODOMETRY.md, Jump recovery)
      global_recovery: true
    relocalize:
      # ~/relocalize service: answer 'timed out' when the registration has not ended after this many seconds (an accepted pose is still published on ~/relocalize/pose) [0.01 .. 3600]
      service_timeout: 30.0
