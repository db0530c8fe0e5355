cmake_minimum_required(VERSION 3.18)
project(insfusion VERSION 0.1.0 LANGUAGES CXX)

# Targets:
#   insfusion::headers  header-only core (Eigen), INTERFACE
#   insfusion::insfusion static library (the batch driver), exported for find_package(insfusion)
#   _core               the pybind11 module (built when scikit-build-core builds the package)
#   C++ unit tests run by ctest (INSFUSION_BUILD_TESTS)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release)
endif()

option(INSFUSION_BUILD_TESTS "Build the C++ unit tests (ctest)" ${PROJECT_IS_TOP_LEVEL})
# scikit-build-core defines SKBUILD (as "2", which option() would read as OFF).
if(DEFINED SKBUILD)
  set(_insfusion_python_default ON)
else()
  set(_insfusion_python_default OFF)
endif()
option(INSFUSION_BUILD_PYTHON "Build the pybind11 module" ${_insfusion_python_default})
option(INSFUSION_NATIVE "Optimize for this machine's CPU (-march=native)" OFF)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(Threads REQUIRED)   # the smoother recomputes a stretch while it smooths the next

# Where the C++ package is installed: under the prefix for a plain install; inside the Python
# package for the wheel, so that `pip install` alone serves a C++ consumer
# (insfusion_DIR = $(python -m insfusion --cmake-dir)).
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)
if(DEFINED SKBUILD)
  set(INSFUSION_INSTALL_INCLUDEDIR insfusion/include)
  set(INSFUSION_INSTALL_LIBDIR insfusion/lib)
else()
  set(INSFUSION_INSTALL_INCLUDEDIR ${CMAKE_INSTALL_INCLUDEDIR})
  set(INSFUSION_INSTALL_LIBDIR ${CMAKE_INSTALL_LIBDIR})
endif()
set(INSFUSION_INSTALL_CMAKEDIR ${INSFUSION_INSTALL_LIBDIR}/cmake/insfusion)

add_library(insfusion_headers INTERFACE)
add_library(insfusion::headers ALIAS insfusion_headers)
target_include_directories(insfusion_headers INTERFACE
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/cpp/include>
  $<INSTALL_INTERFACE:${INSFUSION_INSTALL_INCLUDEDIR}>)
target_link_libraries(insfusion_headers INTERFACE Eigen3::Eigen)
target_compile_features(insfusion_headers INTERFACE cxx_std_17)
set_target_properties(insfusion_headers PROPERTIES EXPORT_NAME headers)

# One translation unit per state layout (the INSFUSION_FOR_EACH_LAYOUT list of layout.hpp).
set(_insfusion_layout_sources "")
foreach(_mb false true)
  foreach(_fe false true)
    foreach(_sf false true)
      set(MAG_BIAS ${_mb})
      set(FIELD_ERROR ${_fe})
      set(SCALE_FACTORS ${_sf})
      set(_src ${CMAKE_CURRENT_BINARY_DIR}/layouts/navigator_${_mb}_${_fe}_${_sf}.cpp)
      configure_file(cpp/src/navigator_instance.cpp.in ${_src} @ONLY)
      list(APPEND _insfusion_layout_sources ${_src})
    endforeach()
  endforeach()
endforeach()
add_library(insfusion STATIC cpp/src/batch.cpp cpp/src/covariance_health.cpp cpp/src/smoother.cpp
  ${_insfusion_layout_sources})
add_library(insfusion::insfusion ALIAS insfusion)
target_link_libraries(insfusion PUBLIC insfusion_headers Threads::Threads)
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(insfusion PRIVATE -Wall -Wextra)
  if(INSFUSION_NATIVE)
    target_compile_options(insfusion PUBLIC -march=native)
  endif()
endif()

if(INSFUSION_BUILD_PYTHON)
  set(PYBIND11_FINDPYTHON ON)
  find_package(pybind11 CONFIG REQUIRED)
  pybind11_add_module(_core
    cpp/python/module.cpp cpp/python/convert.cpp cpp/python/bind_batch.cpp
    cpp/python/bind_navigator.cpp cpp/python/bind_sample_navigator.cpp cpp/python/bind_functions.cpp)
  target_link_libraries(_core PRIVATE insfusion)
  install(TARGETS _core DESTINATION insfusion)
endif()

# The C++ package (headers, static library, CMake files for find_package(insfusion)).
install(TARGETS insfusion_headers insfusion EXPORT insfusionTargets
        ARCHIVE DESTINATION ${INSFUSION_INSTALL_LIBDIR})
install(DIRECTORY cpp/include/insfusion DESTINATION ${INSFUSION_INSTALL_INCLUDEDIR})
install(EXPORT insfusionTargets NAMESPACE insfusion:: DESTINATION ${INSFUSION_INSTALL_CMAKEDIR})
configure_package_config_file(cpp/cmake/insfusionConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/insfusionConfig.cmake
  INSTALL_DESTINATION ${INSFUSION_INSTALL_CMAKEDIR})
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/insfusionConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/insfusionConfig.cmake
              ${CMAKE_CURRENT_BINARY_DIR}/insfusionConfigVersion.cmake
        DESTINATION ${INSFUSION_INSTALL_CMAKEDIR})

if(INSFUSION_BUILD_TESTS)
  enable_testing()
  add_subdirectory(cpp/tests)
endif()
