# Sliding-window smoother and full batch; sources arrive with their issue.
tunnelsam_library(solvers PUBLIC_DEPS tunnelsam::factors)
