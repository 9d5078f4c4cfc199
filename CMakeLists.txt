cmake_minimum_required(VERSION 3.16)
# C is enabled because Debian 12's VTK (pulled in by PCL) needs MPI::MPI_C.
project(tunnelsam VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
# Shared libraries keep PCL/OpenCV/yaml-cpp private: consumers of the installed package
# only need Eigen and Ceres.
option(BUILD_SHARED_LIBS "Build shared libraries" ON)
option(TUNNELSAM_BUILD_TESTS "Build the tests" ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
add_compile_options(-Wall -Wextra)

include(GNUInstallDirs)
set(CMAKE_INSTALL_RPATH "$ORIGIN/../${CMAKE_INSTALL_LIBDIR}")

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(Ceres 2.0 REQUIRED)
find_package(MPI COMPONENTS C QUIET)  # see docs/ENVIRONMENT pitfall (VTK::mpi)
find_package(PCL 1.10 REQUIRED COMPONENTS common io)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs calib3d)
find_package(yaml-cpp REQUIRED)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(spdlog REQUIRED)
find_package(fmt REQUIRED)
find_package(LAPACK REQUIRED)  # dpstrf in the marginaliser, dtrtri in the marginal covariances
# CHOLMOD directly (libsuitesparse-dev): the supernodal factor behind the marginal covariances
# (solvers/marginal_covariance.cc); Ceres uses it too.
find_path(TUNNELSAM_CHOLMOD_INCLUDE cholmod.h PATH_SUFFIXES suitesparse REQUIRED)
find_library(TUNNELSAM_CHOLMOD_LIBRARY cholmod REQUIRED)
find_package(OpenMP REQUIRED COMPONENTS CXX)  # only to keep CHOLMOD on one thread (apps/main.cc)
# ROS1 bags without ROS (Debian's librosbag-storage-dev): rosbag/bag.h pulls in the ROS 2
# pluginlib Debian ships, hence the extra include paths (../shared/docs/ENVIRONMENT.md).
find_package(BZip2 REQUIRED)
find_path(TUNNELSAM_ROSBAG_INCLUDE rosbag/bag.h REQUIRED)
set(TUNNELSAM_ROSBAG_INCLUDE_DIRS /usr/include/pluginlib /usr/include/class_loader
    /usr/include/rcpputils /usr/include/rcutils /usr/include/ament_index_cpp)
set(TUNNELSAM_ROSBAG_LIBRARIES rosbag_storage roscpp_serialization rostime cpp_common console_bridge
    class_loader rcpputils rcutils ament_index_cpp boost_filesystem BZip2::BZip2)

set(TUNNELSAM_VERSION_STRING ${PROJECT_VERSION})
include(cmake/TunnelsamLibrary.cmake)

# Layering: apps -> solvers/frontends -> factors -> core; datasets -> core.
add_subdirectory(core)
add_subdirectory(factors)
add_subdirectory(frontends)
add_subdirectory(solvers)
add_subdirectory(datasets)
add_subdirectory(apps)
add_subdirectory(bench)

if(TUNNELSAM_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()

# ---- install / export: find_package(tunnelsam) ----
include(CMakePackageConfigHelpers)
install(EXPORT tunnelsamTargets NAMESPACE tunnelsam::
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/tunnelsam)
configure_package_config_file(cmake/tunnelsamConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/tunnelsamConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/tunnelsam)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/tunnelsamConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/tunnelsamConfig.cmake
              ${CMAKE_CURRENT_BINARY_DIR}/tunnelsamConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/tunnelsam)
