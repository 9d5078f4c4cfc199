# Sliding-window smoother and full batch (issue 6): state store, per-family factor
# configuration, factor builder, map growth, marginalisation, the estimator (window + batch).
tunnelsam_library(solvers
  SOURCES factor_config.cc state_store.cc factor_builder.cc map_builder.cc marginalizer.cc marginal_covariance.cc estimator.cc
          tag_slam.cc
  PUBLIC_DEPS tunnelsam::frontends
  PRIVATE_DEPS spdlog::spdlog LAPACK::LAPACK)
