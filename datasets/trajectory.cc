#include "datasets/trajectory.h"

#include <ceres/jet.h>

#include <cmath>
#include <memory>
#include <random>

#include "core/common/gravity.h"
#include "core/geometry/so3.h"

namespace tunnelsam {
namespace {

// Minimum-jerk blend 0 -> 1 on [0, 1].
double Blend(double x) {
  x = std::clamp(x, 0.0, 1.0);
  return x * x * x * (10 - 15 * x + 6 * x * x);
}

// Distance covered after tau of a leg of length L and duration T that ramps its speed up
// and down over ta (minimum-jerk speed ramps) and cruises in between.
double LegDistance(double tau, double L, double T, double ta) {
  tau = std::clamp(tau, 0.0, T);
  const double V = L / (T - ta);
  if (tau > T - ta) return L - LegDistance(T - tau, L, T, ta);
  if (tau < ta) {
    const double x = tau / ta;
    return V * ta * x * x * x * x * (2.5 - 3 * x + x * x);
  }
  return 0.5 * V * ta + V * (tau - ta);
}

}  // namespace

bool FlightConfig::IsValid(std::string* why) const {
  auto fail = [&](const char* m) {
    if (why) *why = m;
    return false;
  };
  if (!(max_speed > 0 && min_speed > 0 && min_speed <= max_speed)) {
    return fail("flight: need 0 < min_speed <= max_speed");
  }
  if (!(rest_before >= 0 && climb_time > 0 && hover_time > 0 && rest_after >= 0)) {
    return fail("flight: phase durations must be positive");
  }
  if (!(control_dt > 0 && control_dt <= 0.5)) return fail("flight: control_dt in (0, 0.5] s");
  if (!(oscillation >= 0 && oscillation_hz > 0 && yaw_wobble_hz > 0)) {
    return fail("flight: oscillation amplitudes >= 0, frequencies > 0");
  }
  return true;
}

MavState Trajectory::At(double t_in) const {
  const double t = std::clamp(t_in, 0.0, duration_);
  Eigen::Vector4d d[4];
  spline_.Evaluate(t, 3, d);
  MavState s;
  s.t = t_in;
  s.v_W = d[1].head<3>();
  s.a_W = d[2].head<3>();
  // Attitude and its time derivative through a Jet in t: acceleration (with jerk) and yaw
  // (with yaw rate) in, R and dR/dt out.
  using Jet = ceres::Jet<double, 1>;
  Eigen::Matrix<Jet, 3, 1> a;
  for (int i = 0; i < 3; ++i) a[i] = Jet(d[2][i]), a[i].v[0] = d[3][i];
  Jet yaw(d[0][3]);
  yaw.v[0] = d[1][3];
  const Eigen::Matrix<Jet, 3, 3> RJ = AttitudeFromFlatOutputs(a, yaw);
  Eigen::Matrix3d R, Rdot;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) {
      R(r, c) = RJ(r, c).a;
      Rdot(r, c) = RJ(r, c).v[0];
    }
  }
  s.T_W_B = Pose(Eigen::Quaterniond(R).normalized(), d[0].head<3>());
  s.omega_B = so3::Vee<double>(R.transpose() * Rdot);
  s.specific_force_B = R.transpose() * (s.a_W - GravityW());
  if (t_in < 0 || t_in > duration_) {  // held still outside the flight
    s.v_W.setZero();
    s.a_W.setZero();
    s.omega_B.setZero();
    s.specific_force_B = R.transpose() * (-GravityW());
  }
  return s;
}

Status PlanFlight(const KnotChain& spine, double duration, const FlightConfig& c, uint64_t seed,
                  std::unique_ptr<Trajectory>* out, FlightSummary* summary) {
  std::string why;
  if (!c.IsValid(&why)) return Status::Error(why);
  if (spine.size() < 2) return Status::Error("flight: the tunnel spine needs at least 2 knots");
  const double fixed = c.rest_before + 2 * c.climb_time + c.hover_time + c.rest_after;
  if (!(duration >= fixed + 4.0)) {
    return Status::Error("flight: duration " + std::to_string(duration) +
                         " s is too short; need >= " + std::to_string(fixed + 4.0) +
                         " s for rest, take-off, hover and landing");
  }
  FlightSummary sum;
  sum.duration = duration;
  sum.s_start = std::max(spine.s_front() + 0.5, c.start_s);
  const double s_end = spine.s_back() - c.gate_standoff;
  if (s_end <= sum.s_start + 1.0) return Status::Error("flight: tunnel too short for the flight");
  double L = s_end - sum.s_start;
  double leg = 0.5 * (duration - fixed);
  double hover = c.hover_time;
  // Each leg: speed ramps of ta, cruise at V = L / (leg - ta) in between.
  const double ta = std::min(3.0, leg / 3);
  if (L / (leg - ta) > c.max_speed) {  // the gate is too far for the duration
    L = c.max_speed * (leg - ta);
    if (c.reach_gate) {
      sum.s_start = s_end - L;  // take off closer to the gate
    } else {
      sum.reaches_gate = false;  // turn back early
    }
  } else if (L / (leg - ta) < c.min_speed) {  // too slow: cruise at min speed, hover longer
    const double leg2 = L / c.min_speed + ta;
    hover += 2 * (leg - leg2);
    leg = leg2;
  }
  sum.leg_time = leg;
  sum.hover_time = hover;
  sum.s_turn = sum.s_start + L;
  sum.peak_speed = L / (leg - ta);

  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> phase(0, 2 * M_PI);
  const double py = phase(rng), pz = phase(rng), ppsi = phase(rng);
  const double t_up = c.rest_before, t_fly = t_up + c.climb_time, t_hover = t_fly + leg;
  const double t_back = t_hover + hover, t_down = t_back + leg, t_land = t_down + c.climb_time;
  const double wobble = c.yaw_wobble_deg * M_PI / 180;

  // Desired (s, y, z, yaw) at time t, phase by phase; the B-spline smooths the joins.
  double prev_heading = 0;
  bool have_heading = false;
  auto desired = [&](double t) {
    t = std::clamp(t, 0.0, duration);
    double s;
    if (t < t_fly)
      s = sum.s_start;
    else if (t < t_hover)
      s = sum.s_start + L * Blend((t - t_fly) / leg);
    else if (t < t_back)
      s = sum.s_turn;
    else if (t < t_down)
      s = sum.s_turn - L * Blend((t - t_back) / leg);
    else
      s = sum.s_start;
    const double u = spine.ParameterAtArcLength(s);
    // Airborne fraction: 0 on the floor, 1 in flight.
    double air = 1;
    if (t < t_fly) air = Blend((t - t_up) / c.climb_time);
    if (t > t_down) air = 1 - Blend((t - t_down) / c.climb_time);
    const double floor_z = -(spine.Radius(u) - c.ground_clearance);
    const double osc = c.oscillation * air;
    const double y = air * c.lateral_offset + osc * std::sin(2 * M_PI * c.oscillation_hz * t + py);
    const double z = floor_z + air * (c.vertical_offset - floor_z) +
                     osc * std::sin(2 * M_PI * 0.83 * c.oscillation_hz * t + pz);
    const Eigen::Vector3d tan = spine.Tangent(u);
    double heading = std::atan2(tan.y(), tan.x());
    if (have_heading) heading = prev_heading + std::remainder(heading - prev_heading, 2 * M_PI);
    prev_heading = heading;
    have_heading = true;
    // Turn around while hovering; wobble while airborne.
    const double turn = M_PI * Blend((t - t_hover - 0.15 * hover) / (0.7 * hover));
    const double yaw =
        heading + turn + air * wobble * std::sin(2 * M_PI * c.yaw_wobble_hz * t + ppsi);
    Eigen::Vector4d out;
    out.head<3>() = spine.FromLocal(s, y, z);
    out[3] = yaw;
    return out;
  };
  const int k = 5;
  const double dt = c.control_dt;
  const double t0 = -0.5 * k * dt;
  const int n = static_cast<int>(std::ceil(duration / dt)) + k + 2;
  std::vector<Eigen::Vector4d> ctrl;
  ctrl.reserve(n);
  for (int i = 0; i < n; ++i) ctrl.push_back(desired(t0 + i * dt));
  (void)t_land;
  *out = std::make_unique<Trajectory>(UniformBSpline<4>(k, t0, dt, std::move(ctrl)), duration);
  if (summary) *summary = sum;
  return Status::Ok();
}

}  // namespace tunnelsam
