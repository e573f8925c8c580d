cmake_minimum_required(VERSION 3.22)
project(batchnav VERSION 0.1.0 LANGUAGES CXX)

# One build for the library, the `batchnav` program, tests and benchmarks.
option(BATCHNAV_NATIVE "Compile for the build machine's CPU (-march=native)" ON)
option(BATCHNAV_TESTS "Build the GoogleTest suite" ON)
option(BATCHNAV_BENCH "Build the Google Benchmark binaries" ON)
option(BATCHNAV_BLAS "Hand Eigen's matrix products to OpenBLAS (EIGEN_USE_BLAS)" ON)
option(BATCHNAV_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(BATCHNAV_COLUMN_GUARD "End every state column in 4 KiB of unused memory (core/aligned.hpp)" ON)
option(BATCHNAV_PYTHON "Build the Python package (pybind11; python/)" OFF)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

find_package(box2d 2.4 REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(TBB REQUIRED)
find_package(CLI11 REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(OpenSSL REQUIRED COMPONENTS Crypto)

# Warnings on; results must not depend on the compiler fusing multiply-adds.
# -fno-trapping-math and -fno-math-errno change no result; they let the compiler if-convert
# and vectorise branch-free float code and inline sqrt. -fopenmp-simd reads the `omp simd`
# loop hints and nothing else: the threads are core/parallel's, no OpenMP runtime is linked.
add_compile_options(-Wall -Wextra -ffp-contract=off -fno-trapping-math -fno-math-errno
  -fopenmp-simd)
if(NOT BATCHNAV_COLUMN_GUARD)
  add_compile_definitions(BATCHNAV_NO_COLUMN_GUARD)
endif()
if(BATCHNAV_NATIVE)
  include(CheckCXXCompilerFlag)
  check_cxx_compiler_flag(-march=native BATCHNAV_HAS_MARCH_NATIVE)
  if(BATCHNAV_HAS_MARCH_NATIVE)
    add_compile_options(-march=native)
  endif()
endif()
if(BATCHNAV_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

if(BATCHNAV_PYTHON)
  # The libraries are linked into the Python extension module too.
  set(CMAKE_POSITION_INDEPENDENT_CODE ON)
endif()

add_subdirectory(core)
add_subdirectory(envs)
add_subdirectory(learners)
add_subdirectory(bench)
add_subdirectory(app)
if(BATCHNAV_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(BATCHNAV_PYTHON)
  add_subdirectory(python)
endif()
