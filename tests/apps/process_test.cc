// ConfigureProcess keeps the solvers on the calling thread: SuiteSparse's CHOLMOD opens
// OpenMP regions with a compiled-in num_threads(4) in its supernodal factorisation, which
// OMP_NUM_THREADS does not limit (issue 7: 120 k context switches on test_14).
#include <ceres/ceres.h>
#include <ceres/normal_prior.h>
#include <gtest/gtest.h>

#include <Eigen/Core>
#include <cstdlib>
#include <filesystem>

#include "apps/app_util.h"

namespace {

int ThreadsOfThisProcess() {
  int n = 0;
  for (const auto& e : std::filesystem::directory_iterator("/proc/self/task")) {
    (void)e;
    ++n;
  }
  return n;
}

TEST(ConfigureProcess, SparseCholeskyRunsOnTheCallingThread) {
  if (std::getenv("OMP_MAX_ACTIVE_LEVELS") || std::getenv("OMP_THREAD_LIMIT")) {
    GTEST_SKIP() << "OpenMP limits set in the environment: the user's choice applies";
  }
  tunnelsam::app::ConfigureProcess();
  ASSERT_EQ(ThreadsOfThisProcess(), 1);
  // A dense 200 x 200 normal matrix: one supernode of 40 k entries, far above the size at
  // which CHOLMOD's numeric factorisation goes parallel.
  constexpr int n = 200;
  const Eigen::MatrixXd A = Eigen::MatrixXd::Random(n, n) + 20 * Eigen::MatrixXd::Identity(n, n);
  const Eigen::VectorXd b = Eigen::VectorXd::Random(n);
  Eigen::VectorXd x = Eigen::VectorXd::Zero(n);
  ceres::Problem problem;
  problem.AddResidualBlock(new ceres::NormalPrior(A, b), nullptr, x.data());
  ceres::Solver::Options so;
  so.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
  so.sparse_linear_algebra_library_type = ceres::SUITE_SPARSE;
  so.num_threads = 1;
  so.max_num_iterations = 3;
  ceres::Solver::Summary sum;
  ceres::Solve(so, &problem, &sum);
  ASSERT_TRUE(sum.IsSolutionUsable()) << sum.BriefReport();
  EXPECT_LT((x - b).norm(), 1e-6 * b.norm());  // the prior's minimum is x = b
  EXPECT_EQ(ThreadsOfThisProcess(), 1) << "an OpenMP team was started";
}

}  // namespace
