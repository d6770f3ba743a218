cmake_minimum_required(VERSION 3.18)
project(clutchjudder LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)

find_package(Python REQUIRED COMPONENTS Interpreter Development.Module)
if(Python_VERSION VERSION_LESS 3.12)
  message(FATAL_ERROR "clutchjudder needs Python >= 3.12 (this is Python ${Python_VERSION} at "
                      "${Python_EXECUTABLE}); install it with a Python 3.12 or newer")
endif()
find_package(Threads REQUIRED)
find_package(pybind11 CONFIG REQUIRED)

# SUNDIALS and Eigen come from the build environment's site-packages (wheels
# sundials4py and cmeel-eigen), so a fresh machine needs nothing but pip.
execute_process(
  COMMAND "${Python_EXECUTABLE}" -c
    "import os, sys; print(';'.join(p for d in sys.path for p in (os.path.join(d, 'lib64', 'cmake', 'sundials'), os.path.join(d, 'cmeel.prefix')) if os.path.isdir(p)))"
  OUTPUT_VARIABLE _dependency_dirs OUTPUT_STRIP_TRAILING_WHITESPACE)

find_package(SUNDIALS 7.9 CONFIG REQUIRED PATHS ${_dependency_dirs})
list(APPEND CMAKE_PREFIX_PATH ${_dependency_dirs})
find_package(Eigen3 3.4 CONFIG REQUIRED)
message(STATUS "SUNDIALS ${SUNDIALS_VERSION} from ${SUNDIALS_DIR}; Eigen ${Eigen3_VERSION}")

# The native core: no Python headers here.
add_library(clutchjudder_core STATIC
  cpp/engagement.cpp
  cpp/driveline_model.cpp
  cpp/driveline_engagement.cpp
  cpp/runge_kutta.cpp
  cpp/metrics.cpp
  cpp/batch.cpp
  cpp/sundials_binding_stubs.cpp)
target_include_directories(clutchjudder_core PUBLIC cpp)
target_link_libraries(clutchjudder_core PUBLIC
  Eigen3::Eigen
  SUNDIALS::cvodes_static
  SUNDIALS::arkode_static
  SUNDIALS::nvecserial_static
  SUNDIALS::sunlinsoldense_static
  SUNDIALS::sunmatrixdense_static
  SUNDIALS::core_static
  Threads::Threads)
target_compile_options(clutchjudder_core PRIVATE
  $<$<CXX_COMPILER_ID:GNU,Clang>:-Wall -Wextra>)

# A source install runs where it is built, so the core is compiled for this CPU by default:
# AVX2 and FMA take one paper engagement from 1.34 to 0.94 ms here (benchmarks/run.py). For a
# wheel to run on other machines: pip install . -C cmake.define.CLUTCHJUDDER_NATIVE_ARCH=OFF
option(CLUTCHJUDDER_NATIVE_ARCH "compile the native core for the build machine's CPU" ON)
include(CheckCXXCompilerFlag)
check_cxx_compiler_flag("-march=native" CLUTCHJUDDER_HAS_MARCH_NATIVE)
if(CLUTCHJUDDER_NATIVE_ARCH AND CLUTCHJUDDER_HAS_MARCH_NATIVE)
  target_compile_options(clutchjudder_core PUBLIC -march=native)
  message(STATUS "clutchjudder: native core compiled with -march=native")
endif()

# The Python binding: the only translation unit that includes pybind11.
pybind11_add_module(_core MODULE cpp/bindings.cpp)
target_link_libraries(_core PRIVATE clutchjudder_core)
target_compile_definitions(_core PRIVATE CLUTCHJUDDER_VERSION="${SKBUILD_PROJECT_VERSION}")
install(TARGETS _core DESTINATION clutchjudder)
