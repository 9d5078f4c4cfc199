# Sliding-window smoother and full batch (issue 6). So far: the state store, the per-family
# factor configuration and the factor builder; the window and the batch driver arrive with
# the rest of issue 6.
tunnelsam_library(solvers
  SOURCES factor_config.cc state_store.cc factor_builder.cc map_builder.cc marginalizer.cc
  PUBLIC_DEPS tunnelsam::frontends)
