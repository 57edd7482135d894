# The native core of bracing: a C++17 engine on Pinocchio's C++ API, built as the Python extension
# bracing._native (nanobind). It is optional: without a C++ compiler, without nanobind or without a
# usable Pinocchio config (the pin wheel's cmeel prefix), CMake says why and installs nothing, and
# the package is a pure Python install (bracing.engines falls back to the Python engine).
#
#   BRACING_NATIVE=AUTO (default) build when possible, ON: fail when not possible, OFF: never build.
#   pip install -e . -Ccmake.define.BRACING_NATIVE=OFF   gives the pure Python install on purpose.
cmake_minimum_required(VERSION 3.18...3.31)
project(bracing_native LANGUAGES NONE)

set(BRACING_NATIVE "AUTO" CACHE STRING "Build the native core: AUTO, ON or OFF")
set_property(CACHE BRACING_NATIVE PROPERTY STRINGS AUTO ON OFF)

function(bracing_skip reason)
  if(BRACING_NATIVE STREQUAL "ON")
    message(FATAL_ERROR "bracing: the native core cannot be built: ${reason}")
  endif()
  message(WARNING "bracing: building without the native core (pure Python install): ${reason}")
endfunction()

# The data folders go into the wheel as bracing/_data (bracing/resources.py finds them there when
# the package is not a checkout), with or without the native core.
install(DIRECTORY robots scenarios maps DESTINATION bracing/_data)

if(BRACING_NATIVE STREQUAL "OFF")
  message(STATUS "bracing: BRACING_NATIVE=OFF, pure Python install")
  return()
endif()

include(CheckLanguage)
check_language(CXX)
if(NOT CMAKE_CXX_COMPILER)
  bracing_skip("no C++ compiler found (Debian/Ubuntu: apt install g++)")
  return()
endif()
enable_language(CXX)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

# The pin wheel keeps pinocchioConfig.cmake and its dependencies (Eigen from cmeel-eigen, urdfdom
# headers, Boost, coal) under <site-packages>/cmeel.prefix; ask the build interpreter for every
# such prefix on its sys.path.
find_package(Python 3.11 COMPONENTS Interpreter Development.Module QUIET)
if(NOT Python_FOUND)
  bracing_skip("no Python development headers found")
  return()
endif()
execute_process(
  COMMAND "${Python_EXECUTABLE}" -c
    "import os, sys; print(';'.join(p for p in (os.path.join(s, 'cmeel.prefix') for s in sys.path if s) if os.path.isdir(p)))"
  OUTPUT_VARIABLE BRACING_CMEEL_PREFIXES OUTPUT_STRIP_TRAILING_WHITESPACE)
list(PREPEND CMAKE_PREFIX_PATH ${BRACING_CMEEL_PREFIXES})
execute_process(
  COMMAND "${Python_EXECUTABLE}" -c "import nanobind; print(nanobind.cmake_dir())"
  OUTPUT_VARIABLE nanobind_ROOT OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)

find_package(nanobind CONFIG QUIET)
if(NOT nanobind_FOUND)
  bracing_skip("nanobind not found (pip install nanobind)")
  return()
endif()
find_package(pinocchio 4.1 CONFIG QUIET)
if(NOT pinocchio_FOUND OR NOT TARGET pinocchio::pinocchio_default)
  bracing_skip("no usable Pinocchio CMake config (pin, cmeel-eigen and cmeel-urdfdom-headers "
               "from PyPI provide it; searched ${BRACING_CMEEL_PREFIXES})")
  return()
endif()
message(STATUS "bracing: native core against pinocchio ${pinocchio_VERSION} from ${pinocchio_DIR}")

# One translation unit per concept. Only rigid_body.cpp and model_io.cpp include Pinocchio (they
# take about a minute each); the others see Eigen only and recompile in seconds.
nanobind_add_module(_native NOMINSIZE
  src/module.cpp
  src/probes.cpp
  src/problem.cpp
  src/model_io.cpp
  src/rigid_body.cpp
  src/constraint.cpp
  src/motor.cpp
  src/spd.cpp
  src/dynamics.cpp
  src/control.cpp
  src/estimator.cpp
  src/placement.cpp
  src/sensors.cpp
  src/closed_loop.cpp
  src/derivatives.cpp
  src/linearize.cpp
  src/integrate.cpp
  src/events.cpp
  src/simulate.cpp)
target_include_directories(_native PRIVATE src)
target_link_libraries(_native PRIVATE pinocchio::pinocchio_default)
target_compile_definitions(_native PRIVATE BRACING_PINOCCHIO_VERSION="${pinocchio_VERSION}")
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(_native PRIVATE -Wall -Wextra -Wno-unused-parameter)
  if(BRACING_SANITIZE)
    target_compile_options(_native PRIVATE -fsanitize=address,undefined -fno-omit-frame-pointer)
    target_link_options(_native PRIVATE -fsanitize=address,undefined)
  endif()
endif()
# The module sits in <site-packages>/bracing/; the pin wheel's libraries in
# <site-packages>/cmeel.prefix/lib.
set_target_properties(_native PROPERTIES
  INSTALL_RPATH "$ORIGIN/../cmeel.prefix/lib"
  BUILD_WITH_INSTALL_RPATH OFF)
install(TARGETS _native LIBRARY DESTINATION bracing)
