# Velodyne VLP-16 on top of the frame, 10 cm above the IMU, axes aligned with the body.
lidar0:
  model: VLP-16
  T_lidar_imu:
  - [1, 0, 0, 0]
  - [0, 1, 0, 0]
  - [0, 0, 1, -0.10]
  - [0, 0, 0, 1]
  range_noise_sigma: 0.03          # [m] (datasheet: +-3 cm)
  angular_noise_sigmas: [0.0005, 0.0005]  # azimuth, elevation [rad]
  min_range: 0.5
  max_range: 100.0
  rings: 16
  rate: 10.0
