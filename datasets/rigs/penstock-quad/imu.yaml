# MEMS IMU at 200 Hz (ADIS16448-class densities, as in the EuRoC calibration).
accelerometer_noise_density: 2.0e-3   # [m/s^2/sqrt(Hz)]
accelerometer_random_walk: 3.0e-3     # [m/s^3/sqrt(Hz)]
gyroscope_noise_density: 1.6968e-4    # [rad/s/sqrt(Hz)]
gyroscope_random_walk: 1.9393e-5      # [rad/s^2/sqrt(Hz)]
update_rate: 200.0                    # [Hz]
