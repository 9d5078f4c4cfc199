// A smooth continuous-time MAV flight through a tunnel: rest, take-off, flight along the
// spine holding a lateral/vertical offset with controller-like oscillations and yaw wobble,
// hover short of the gate while turning around, return, land, rest. Position and yaw are a
// degree-5 uniform B-spline (C^4); attitude follows from differential flatness (thrust
// along body z), so acceleration, attitude and angular velocity are continuous and the
// simulated IMU is exactly consistent with the ground truth.
#pragma once

#include <memory>
#include <string>

#include "core/common/status.h"
#include "core/geometry/se3.h"
#include "core/map/knot_chain.h"
#include "datasets/bspline.h"

namespace tunnelsam {

struct FlightConfig {
  double max_speed = 3.0;          // peak axial speed limit [m/s]
  double min_speed = 0.5;          // below this the extra time is spent hovering [m/s]
  double rest_before = 2.0;        // still on the floor before take-off [s] (static init)
  double climb_time = 3.0;         // take-off and landing duration [s]
  double hover_time = 4.0;         // hover near the gate, turning around [s]
  double rest_after = 1.0;         // still on the floor after landing [s]
  double start_s = 3.0;            // take-off arc length [m]
  double gate_standoff = 2.5;      // hover this far before the end of the tunnel [m]
  double lateral_offset = 0.25;    // y in A(s) while flying [m]
  double vertical_offset = -0.2;   // z in A(s) while flying [m]
  double ground_clearance = 0.15;  // body above the floor at rest [m]
  double oscillation = 0.06;       // amplitude of controller-like position oscillations [m]
  double oscillation_hz = 0.35;    // their frequency [Hz]
  double yaw_wobble_deg = 4.0;     // yaw wobble amplitude [deg]
  double yaw_wobble_hz = 0.25;     // its frequency [Hz]
  double control_dt = 0.1;         // B-spline control point spacing [s]
  bool reach_gate = true;          // too far for max_speed: take off closer (else turn early)

  bool IsValid(std::string* why) const;
  template <class V>
  void Visit(V& v) {
    v("max_speed", max_speed, "peak axial speed limit [m/s]");
    v("min_speed", min_speed, "slower flights hover longer instead [m/s]");
    v("rest_before", rest_before, "still on the floor before take-off [s]");
    v("climb_time", climb_time, "take-off / landing duration [s]");
    v("hover_time", hover_time, "hover near the gate while turning around [s]");
    v("rest_after", rest_after, "still on the floor after landing [s]");
    v("start_s", start_s, "take-off arc length [m]");
    v("gate_standoff", gate_standoff, "hover this far before the tunnel end [m]");
    v("lateral_offset", lateral_offset, "y in A(s) while flying [m]");
    v("vertical_offset", vertical_offset, "z in A(s) while flying [m]");
    v("ground_clearance", ground_clearance, "body above the floor at rest [m]");
    v("oscillation", oscillation, "position oscillation amplitude [m]");
    v("oscillation_hz", oscillation_hz, "position oscillation frequency [Hz]");
    v("yaw_wobble_deg", yaw_wobble_deg, "yaw wobble amplitude [deg]");
    v("yaw_wobble_hz", yaw_wobble_hz, "yaw wobble frequency [Hz]");
    v("control_dt", control_dt, "B-spline control point spacing [s]");
    v("reach_gate", reach_gate, "if the gate is too far: take off closer (else turn back early)");
  }
};

struct MavState {
  double t = 0;
  Pose T_W_B;
  Eigen::Vector3d v_W = Eigen::Vector3d::Zero();
  Eigen::Vector3d a_W = Eigen::Vector3d::Zero();
  Eigen::Vector3d omega_B = Eigen::Vector3d::Zero();  // body angular velocity [rad/s]
  // What a perfect accelerometer reads: R^T (a - g) [m/s^2].
  Eigen::Vector3d specific_force_B = Eigen::Vector3d::Zero();
};

// What the flight planner decided (for logs and reports).
struct FlightSummary {
  double duration = 0, leg_time = 0, hover_time = 0;
  double s_start = 0, s_turn = 0, peak_speed = 0;
  bool reaches_gate = true;
};

class Trajectory {
 public:
  Trajectory(UniformBSpline<4> spline, double duration)
      : spline_(std::move(spline)), duration_(duration) {}
  double duration() const { return duration_; }
  MavState At(double t) const;

 private:
  UniformBSpline<4> spline_;  // x, y, z, yaw
  double duration_;
};

// Plans a flight of `duration` seconds in the tunnel described by `spine` (which ends at
// the gate). Fails if the duration is too short for take-off, hover and landing.
Status PlanFlight(const KnotChain& spine, double duration, const FlightConfig& config,
                  uint64_t seed, std::unique_ptr<Trajectory>* out, FlightSummary* summary);

// Attitude from the flat outputs (acceleration, yaw): body z along a - g, body x towards
// the yaw heading. Templated so ceres::Jet gives its time derivative exactly.
template <typename T>
Eigen::Matrix<T, 3, 3> AttitudeFromFlatOutputs(const Eigen::Matrix<T, 3, 1>& a_W, const T& yaw) {
  using std::cos;
  using std::sin;
  Eigen::Matrix<T, 3, 1> thrust = a_W;
  thrust.z() += T(9.81);
  const Eigen::Matrix<T, 3, 1> z = thrust.normalized();
  const Eigen::Matrix<T, 3, 1> xc(cos(yaw), sin(yaw), T(0));
  const Eigen::Matrix<T, 3, 1> y = z.cross(xc).normalized();
  Eigen::Matrix<T, 3, 3> R;
  R.col(0) = y.cross(z);
  R.col(1) = y;
  R.col(2) = z;
  return R;
}

}  // namespace tunnelsam
