# diffbot.dcmotor MuJoCo plugin, built by scikit-build-core during
# `pip install -e .` (or `pip install .`) against the headers and library of the
# mujoco wheel in the build environment (pinned in pyproject.toml's
# [build-system] requires, the same version as the runtime dependency).
#
# Stand-alone: cmake -S native -B build/native -DPython_EXECUTABLE=$PWD/.venv/bin/python
#              (or -DMUJOCO_PACKAGE_DIR=<site-packages>/mujoco)
#              cmake --build build/native
cmake_minimum_required(VERSION 3.18)
project(diffbot_dcmotor LANGUAGES C)

# --- the mujoco wheel: headers in <pkg>/include, libmujoco.so.<version> in <pkg>
set(MUJOCO_PACKAGE_DIR "" CACHE PATH "directory of the mujoco Python package (default: ask Python)")
set(MUJOCO_DIR "${MUJOCO_PACKAGE_DIR}")
if(NOT MUJOCO_DIR)
  find_package(Python COMPONENTS Interpreter REQUIRED)
  execute_process(
    COMMAND "${Python_EXECUTABLE}" -c
      "import importlib.util; s = importlib.util.find_spec('mujoco'); print(s.submodule_search_locations[0] if s else '')"
    OUTPUT_VARIABLE MUJOCO_DIR OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE _rc)
  if(NOT _rc EQUAL 0 OR NOT MUJOCO_DIR)
    message(FATAL_ERROR "diffbot.dcmotor: the mujoco Python package is not importable by "
                        "${Python_EXECUTABLE}; it is a build requirement (pyproject.toml)")
  endif()
endif()
set(MUJOCO_INCLUDE_DIR "${MUJOCO_DIR}/include")
if(NOT EXISTS "${MUJOCO_INCLUDE_DIR}/mujoco/mujoco.h")
  message(FATAL_ERROR "diffbot.dcmotor: no MuJoCo headers in ${MUJOCO_INCLUDE_DIR}")
endif()

# version the headers declare (mjVERSION_HEADER = 1000000 major + 1000 minor + patch)
file(STRINGS "${MUJOCO_INCLUDE_DIR}/mujoco/mujoco.h" _ver REGEX "^#define mjVERSION_HEADER ")
string(REGEX REPLACE "^#define mjVERSION_HEADER +([0-9]+).*" "\\1" MUJOCO_VERSION_HEADER "${_ver}")
math(EXPR _major "${MUJOCO_VERSION_HEADER} / 1000000")
math(EXPR _minor "(${MUJOCO_VERSION_HEADER} / 1000) % 1000")
math(EXPR _patch "${MUJOCO_VERSION_HEADER} % 1000")
set(MUJOCO_VERSION "${_major}.${_minor}.${_patch}")

# not find_library: its cached result would point into a previous build's
# (deleted) isolated environment; look again on every configure
set(MUJOCO_LIBRARY "${MUJOCO_DIR}/libmujoco.so.${MUJOCO_VERSION}")
if(NOT EXISTS "${MUJOCO_LIBRARY}")
  message(FATAL_ERROR "diffbot.dcmotor: no libmujoco.so.${MUJOCO_VERSION} in ${MUJOCO_DIR} "
                      "(only Linux wheels are supported)")
endif()
message(STATUS "diffbot.dcmotor: MuJoCo ${MUJOCO_VERSION} (${MUJOCO_VERSION_HEADER}) from ${MUJOCO_DIR}")

# --- the plugin library
add_library(diffbot_dcmotor SHARED diffbot_dcmotor.c)
target_include_directories(diffbot_dcmotor PRIVATE "${MUJOCO_INCLUDE_DIR}")
target_link_libraries(diffbot_dcmotor PRIVATE "${MUJOCO_LIBRARY}" m)
set_target_properties(diffbot_dcmotor PROPERTIES
  C_STANDARD 11
  C_STANDARD_REQUIRED ON
  C_VISIBILITY_PRESET hidden
  # installed as <site-packages>/diffbot_mj/_native/: find the wheel's libmujoco
  # even when loaded before it (normally it is already loaded by `import mujoco`)
  INSTALL_RPATH "$ORIGIN/../../mujoco"
  BUILD_RPATH "${MUJOCO_DIR}")
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "" FORCE)
endif()
# -ffp-contract=off: no fused multiply-add, the same arithmetic as the Python
# reference (parity tests compare trajectories to 1e-12)
target_compile_options(diffbot_dcmotor PRIVATE -O2 -ffp-contract=off -fno-fast-math -Wall -Wextra)

# A checking build for tests (tests/test_plugin_parse.py): e.g.
#   -DDIFFBOT_SANITIZE=address,undefined
# UBSan aborts on the first finding (no recovery), so a finding fails the test.
# Never for the installed library: the sanitizer runtime must be preloaded.
set(DIFFBOT_SANITIZE "" CACHE STRING "sanitizers for a checking build (-fsanitize=...), empty: none")
if(DIFFBOT_SANITIZE)
  # -U__SANITIZE_ADDRESS__: the wheel's libmujoco is not an ASan build, so the
  # plugin must call its ordinary mj_markStack, not mjsan.h's mj__markStack
  target_compile_options(diffbot_dcmotor PRIVATE -fsanitize=${DIFFBOT_SANITIZE}
                         -fno-sanitize-recover=all -fno-omit-frame-pointer -g -U__SANITIZE_ADDRESS__)
  target_link_options(diffbot_dcmotor PRIVATE -fsanitize=${DIFFBOT_SANITIZE})
endif()

# what it was built against, read by diffbot_mj.native before loading it
configure_file(build_info.json.in "${CMAKE_CURRENT_BINARY_DIR}/build_info.json" @ONLY)

install(TARGETS diffbot_dcmotor LIBRARY DESTINATION diffbot_mj/_native)
install(FILES "${CMAKE_CURRENT_BINARY_DIR}/build_info.json" DESTINATION diffbot_mj/_native)
