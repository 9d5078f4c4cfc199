# tunnelsam_library(<name> [NO_HEADERS] SOURCES ... PUBLIC_DEPS ... PRIVATE_DEPS ...)
# Creates tunnelsam_<name> (alias tunnelsam::<name>), installs it and the headers of its folder
# (NO_HEADERS: a second library of a folder whose first one installs them).
function(tunnelsam_library name)
  cmake_parse_arguments(ARG "NO_HEADERS" "" "SOURCES;PUBLIC_DEPS;PRIVATE_DEPS" ${ARGN})
  set(target tunnelsam_${name})
  if(ARG_SOURCES)
    add_library(${target} ${ARG_SOURCES})
    target_link_libraries(${target} PUBLIC ${ARG_PUBLIC_DEPS} PRIVATE ${ARG_PRIVATE_DEPS})
    # Every library names what it links (a missing dependency is a link error here, not at
    # the first run of a binary that happens not to pull it in through another library).
    target_link_options(${target} PRIVATE -Wl,--no-undefined)
    target_include_directories(${target} PUBLIC
      $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>
      $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/tunnelsam>)
    set_target_properties(${target} PROPERTIES EXPORT_NAME ${name} OUTPUT_NAME tunnelsam_${name})
  else()
    # Header-only layer (factors are header-only functors for AutoDiffCostFunction).
    add_library(${target} INTERFACE)
    target_link_libraries(${target} INTERFACE ${ARG_PUBLIC_DEPS})
    target_include_directories(${target} INTERFACE
      $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>
      $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/tunnelsam>)
    set_target_properties(${target} PROPERTIES EXPORT_NAME ${name})
  endif()
  add_library(tunnelsam::${name} ALIAS ${target})
  install(TARGETS ${target} EXPORT tunnelsamTargets
          LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
          ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
          RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
  if(NOT ARG_NO_HEADERS)
    install(DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/tunnelsam/${name}
            FILES_MATCHING PATTERN "*.h" PATTERN "yaml_util.h" EXCLUDE)
  endif()
endfunction()
