# Sliding-window smoother and full batch (issue 6): state store, per-family factor
# configuration, factor builder, map growth, marginalisation, the estimator (window + batch).
# TagSLAM-compatible tag SLAM (issue 7) and the marginal covariances it shares with the
# estimator are their own library without the lidar frontends (no PCL; core/CMakeLists.txt).
tunnelsam_library(solvers_tags NO_HEADERS
  SOURCES tag_slam.cc marginal_covariance.cc
  PUBLIC_DEPS tunnelsam::frontends_tags
  PRIVATE_DEPS spdlog::spdlog LAPACK::LAPACK ${TUNNELSAM_CHOLMOD_LIBRARY})
target_include_directories(tunnelsam_solvers_tags SYSTEM PRIVATE ${TUNNELSAM_CHOLMOD_INCLUDE})
tunnelsam_library(solvers
  SOURCES factor_config.cc state_store.cc factor_builder.cc map_builder.cc marginalizer.cc estimator.cc
  PUBLIC_DEPS tunnelsam::frontends tunnelsam::solvers_tags
  PRIVATE_DEPS spdlog::spdlog LAPACK::LAPACK)
