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

# Optional planar scanners of the thesis' ch. 4-5 rigs (Hokuyo UST-20LX: 270 deg, 0.25 deg,
# 40 Hz): lidar1 level on top, lidar2 below the frame pitched 60 deg down (as the bottom
# lidar of ozaslan/calibration's ins_khex rig). `tunnelsam simulate --planar-lidars`.
lidar1:
  model: UST-20LX
  T_lidar_imu:
  - [1, 0, 0, 0]
  - [0, 1, 0, 0]
  - [0, 0, 1, -0.08]
  - [0, 0, 0, 1]
  range_noise_sigma: 0.015
  angular_noise_sigmas: [0.0005, 0.0]
  min_range: 0.06
  max_range: 20.0
  rings: 1
  rate: 40.0
lidar2:
  model: UST-20LX
  T_lidar_imu:
  - [0.5000000000, -0.0000000000, -0.8660254038, -0.0942820323]
  - [0.0000000000, 1.0000000000, 0.0000000000, 0.0000000000]
  - [0.8660254038, 0.0000000000, 0.5000000000, -0.0033012702]
  - [0.0000000000, 0.0000000000, 0.0000000000, 1.0000000000]
  range_noise_sigma: 0.015
  angular_noise_sigmas: [0.0005, 0.0]
  min_range: 0.06
  max_range: 20.0
  rings: 1
  rate: 40.0
