# Sensor frontends (lidar, camera, tags, imu buffering); sources arrive with their issues.
tunnelsam_library(frontends PUBLIC_DEPS tunnelsam::factors)
