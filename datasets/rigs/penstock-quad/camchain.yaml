# Four fisheye cameras of the thesis' penstock rig (chapter 8): intrinsics from TagSLAM's
# test_14 cameras.yaml, extrinsics T_rig_cam from its camera_poses.yaml (rig = IMU here),
# masks (arm and propeller occlusions) from ozaslan/calibration (MIT, see LICENSE-masks).
cam0:
  camera_model: pinhole
  intrinsics: [470.338, 470.521, 639.698, 524.42]
  distortion_model: equidistant
  distortion_coeffs: [-0.013211, -0.00988947, 0.0121051, -0.00452971]
  resolution: [1280, 1024]
  T_cam_imu:
  - [0.0000022043, 0.7071459816, -0.7070675785, -0.0707185183]
  - [-1.0000000000, 0.0000022043, -0.0000009130, -0.0000002850]
  - [0.0000009130, 0.7070675785, 0.7071459817, -0.1414174359]
  - [0.0000000000, 0.0000000000, 0.0000000000, 1.0000000000]
  mask: inspot_bottom_left_cam_mask.png
cam1:
  camera_model: pinhole
  intrinsics: [467.815, 467.971, 641.13, 511.084]
  distortion_model: equidistant
  distortion_coeffs: [-0.0144969, -0.00155277, 0.00396197, -0.00200986]
  resolution: [1280, 1024]
  T_cam_imu:
  - [0.0232113270, 0.6739933846, 0.7383726375, -0.0491224692]
  - [0.9996879218, -0.0224706980, -0.0109145180, -0.0079265491]
  - [0.0092354356, 0.7383955480, -0.6743046207, -0.1658434916]
  - [0.0000000000, 0.0000000000, 0.0000000000, 1.0000000000]
  mask: inspot_bottom_right_cam_mask.png
cam2:
  camera_model: pinhole
  intrinsics: [472.938, 472.862, 638.667, 514.481]
  distortion_model: equidistant
  distortion_coeffs: [0.000221074, -0.0302259, 0.0280996, -0.00926951]
  resolution: [1280, 1024]
  T_cam_imu:
  - [-0.0205619752, -0.5809421865, -0.8136850626, -0.0801069817]
  - [0.9997415316, -0.0198427404, -0.0110966465, -0.0109049904]
  - [-0.0096992314, -0.8137029197, 0.5812000373, -0.1351039026]
  - [0.0000000000, 0.0000000000, 0.0000000000, 1.0000000000]
  mask: inspot_top_left_cam_mask.png
cam3:
  camera_model: pinhole
  intrinsics: [471.777, 471.863, 629.462, 515.161]
  distortion_model: equidistant
  distortion_coeffs: [-0.0188628, 0.00123258, 0.00485599, -0.00313224]
  resolution: [1280, 1024]
  T_cam_imu:
  - [-0.0137955399, -0.7968774426, 0.6039834638, -0.0519465247]
  - [-0.9996115763, 0.0256195863, 0.0109696529, 0.0241074671]
  - [-0.0242152755, -0.6035975300, -0.7969213526, -0.1705247086]
  - [0.0000000000, 0.0000000000, 0.0000000000, 1.0000000000]
  mask: inspot_top_right_cam_mask.png
