# Sliding-window smoother and full batch (issue 6). So far: the state store and the per-family
# factor configuration; the factor builder, window and batch arrive with the rest of issue 6.
tunnelsam_library(solvers
  SOURCES factor_config.cc state_store.cc
  PUBLIC_DEPS tunnelsam::factors)
