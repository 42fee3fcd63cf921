# The compiled backend of ocr (issue 21): one extension, ocr._native, built by scikit-build-core
# when `pip install .` finds a C++17 compiler and Pinocchio's CMake package (the `pin` wheel's
# cmeel prefix, a build requirement). Whatever stops it, the wheel is still built, pure Python:
# - no C++ compiler, or no Pinocchio/nanobind package: this file installs only
#   ocr/_native_info.py saying why, and returns;
# - a failing compile or link: scikit-build-core's `if.failed` override (pyproject.toml) builds
#   the wheel again without CMake.
# ocr/_native_info.py records the pin version the extension was built against: the libraries
# carry no version suffix, so ocr.backend loads the extension only against that exact pin.
cmake_minimum_required(VERSION 3.18)
project(ocr_native LANGUAGES NONE)

set(OCR_INFO "${CMAKE_CURRENT_BINARY_DIR}/_native_info.py")

function(ocr_pure_python reason)
  message(NOTICE "ocr: the compiled backend is not built (${reason}): installed the pure-Python backend")
  file(WRITE "${OCR_INFO}"
       "\"\"\"Written at install: the compiled backend was not built.\"\"\"\n\n"
       "BUILT = False\nREASON = \"${reason}\"\nPIN_VERSION = \"\"\n")
  install(FILES "${OCR_INFO}" DESTINATION ocr)
endfunction()

if(DEFINED ENV{OCR_NO_COMPILE} AND NOT "$ENV{OCR_NO_COMPILE}" STREQUAL ""
   AND NOT "$ENV{OCR_NO_COMPILE}" STREQUAL "0")
  ocr_pure_python("OCR_NO_COMPILE was set at install")
  return()
endif()

include(CheckLanguage)
check_language(CXX)
if(NOT CMAKE_CXX_COMPILER)
  ocr_pure_python("no working C++ compiler at install")
  return()
endif()
enable_language(CXX)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
include(CheckCXXSourceCompiles)
check_cxx_source_compiles("#include <optional>\nint main() { std::optional<int> x{1}; return *x - 1; }"
                          OCR_HAVE_CXX17)
if(NOT OCR_HAVE_CXX17)
  ocr_pure_python("the C++ compiler has no C++17")
  return()
endif()

find_package(Python 3.10 COMPONENTS Interpreter Development.Module REQUIRED)

# The cmeel prefixes of the build environment (pin, cmeel-eigen, cmeel-urdfdom-headers, boost),
# in the order of its sys.path: every one, since `python -m cmeel cmake` prints only the first,
# which need not hold Eigen when other site folders are on the path.
execute_process(COMMAND "${Python_EXECUTABLE}" -c
                "import os, sys; print(';'.join(os.path.join(p, 'cmeel.prefix') for p in sys.path if os.path.isdir(os.path.join(p, 'cmeel.prefix'))))"
                OUTPUT_VARIABLE OCR_CMEEL_PREFIXES OUTPUT_STRIP_TRAILING_WHITESPACE
                RESULT_VARIABLE OCR_CMEEL_RC ERROR_QUIET)
if(OCR_CMEEL_RC EQUAL 0 AND OCR_CMEEL_PREFIXES)
  list(PREPEND CMAKE_PREFIX_PATH ${OCR_CMEEL_PREFIXES})
endif()
execute_process(COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
                OUTPUT_VARIABLE OCR_NANOBIND_DIR OUTPUT_STRIP_TRAILING_WHITESPACE
                RESULT_VARIABLE OCR_NANOBIND_RC ERROR_QUIET)
if(OCR_NANOBIND_RC EQUAL 0)
  list(PREPEND CMAKE_PREFIX_PATH "${OCR_NANOBIND_DIR}")
endif()

find_package(nanobind CONFIG QUIET)
if(NOT nanobind_FOUND)
  ocr_pure_python("nanobind's CMake package was not found")
  return()
endif()
find_package(pinocchio CONFIG QUIET)
if(NOT pinocchio_FOUND)
  ocr_pure_python("Pinocchio's CMake package (pin, cmeel-eigen, cmeel-urdfdom-headers, OpenMP) was not found")
  return()
endif()
# Boost.Python, for boost::python::extract<pinocchio::Model&> (FindBoost's module mode, as
# pinocchio's own package config looks Boost up).
set(OCR_BOOST_PYTHON "python${Python_VERSION_MAJOR}${Python_VERSION_MINOR}")
find_package(Boost QUIET COMPONENTS ${OCR_BOOST_PYTHON})
if(NOT TARGET Boost::${OCR_BOOST_PYTHON})
  ocr_pure_python("Boost.Python (boost_${OCR_BOOST_PYTHON}) was not found in pin's prefix")
  return()
endif()

# Only the signatures libpinocchio_default instantiates are called (see src/native/): no
# Pinocchio template is instantiated here. NOMINSIZE: nanobind's default -Os leaves Eigen's
# small products as calls, not inlined loops (the compiled period ran about 2x slower).
nanobind_add_module(_native NB_STATIC NOMINSIZE src/native/ocr_native.cpp src/native/period.cpp
                    src/native/task_kinematics.cpp src/native/pid.cpp src/native/run.cpp)
target_link_libraries(_native PRIVATE pinocchio::pinocchio_default Boost::${OCR_BOOST_PYTHON})
# Bit-for-bit the arithmetic of the Python RK4: no fused multiply-add contraction.
target_compile_options(_native PRIVATE -ffp-contract=off)
# pin's libraries at run time: import pinocchio loads them first; the rpath is for the
# extension imported on its own from a site-packages with pin's cmeel prefix beside ocr/.
set_target_properties(_native PROPERTIES INSTALL_RPATH "$ORIGIN/../cmeel.prefix/lib"
                      BUILD_WITH_INSTALL_RPATH OFF)
install(TARGETS _native LIBRARY DESTINATION ocr)

file(WRITE "${OCR_INFO}"
     "\"\"\"Written at install: the compiled backend was built against this pin.\"\"\"\n\n"
     "BUILT = True\nREASON = \"\"\nPIN_VERSION = \"${pinocchio_VERSION}\"\n"
     "COMPILER = \"${CMAKE_CXX_COMPILER_ID} ${CMAKE_CXX_COMPILER_VERSION}\"\n")
install(FILES "${OCR_INFO}" DESTINATION ocr)
message(STATUS "ocr: compiled backend against pin ${pinocchio_VERSION}")
