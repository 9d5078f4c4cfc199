#include "solvers/factor_config.h"

#include <ceres/loss_function.h>

#include <cmath>
#include <utility>

namespace tunnelsam {

bool FactorFamilyConfig::IsValid(const std::string& family, std::string* why) const {
  const bool known = loss == "none" || loss == "huber" || loss == "cauchy" || loss == "soft_l1" ||
                     loss == "arctan" || loss == "tukey";
  if (!known) {
    if (why) *why = "factors." + family + ".loss: unknown loss '" + loss + "'";
    return false;
  }
  if (!(std::isfinite(weight) && weight > 0 && std::isfinite(loss_scale) && loss_scale > 0)) {
    if (why) *why = "factors." + family + ": weight and loss_scale must be finite and > 0";
    return false;
  }
  return true;
}

ceres::LossFunction* FactorFamilyConfig::MakeLoss() const {
  ceres::LossFunction* l = nullptr;
  const double a = loss_scale;
  if (loss == "huber") {
    l = new ceres::HuberLoss(a);
  } else if (loss == "cauchy") {
    l = new ceres::CauchyLoss(a);
  } else if (loss == "soft_l1") {
    l = new ceres::SoftLOneLoss(a);
  } else if (loss == "arctan") {
    l = new ceres::ArctanLoss(a);
  } else if (loss == "tukey") {
    l = new ceres::TukeyLoss(a);
  }
  if (weight == 1.0) return l;
  return new ceres::ScaledLoss(l, weight, ceres::TAKE_OWNERSHIP);
}

bool FactorsConfig::IsValid(std::string* why) const {
  // Families named for configs and ablation scripts whose factors do not exist yet: enabling
  // one must not silently change nothing.
  for (const auto& [name, family] :
       {std::pair<const char*, const FactorFamilyConfig*>{"flow", &flow}}) {
    if (family->enabled) {
      if (why) *why = std::string("factors.") + name + ".enabled: not implemented yet";
      return false;
    }
  }
  if (!(std::isfinite(cylinder_degenerate_sigma) && cylinder_degenerate_sigma >= 0)) {
    if (why) *why = "factors.cylinder_degenerate_sigma: must be finite and >= 0";
    return false;
  }
  return imu.IsValid("imu", why) && bias.IsValid("bias", why) &&
         cylinder.IsValid("cylinder", why) && normal_tangent.IsValid("normal_tangent", why) &&
         knot_chain.IsValid("knot_chain", why) && watson.IsValid("watson", why) &&
         prior.IsValid("prior", why) && zero_velocity.IsValid("zero_velocity", why) &&
         rest_gravity.IsValid("rest_gravity", why) && flow.IsValid("flow", why) &&
         tags.IsValid("tags", why) && wall.IsValid("wall", why);
}

}  // namespace tunnelsam
