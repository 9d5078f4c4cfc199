# Factors are header-only functors (one per header) for ceres::AutoDiffCostFunction.
tunnelsam_library(factors PUBLIC_DEPS tunnelsam::core)
