add_library(batchnav_learners adam.cpp buffers.cpp ddpg.cpp learner_settings.cpp network.cpp
  mddpg.cpp ppo.cpp safetensors.cpp state_io.cpp trainer.cpp)
target_link_libraries(batchnav_learners PUBLIC batchnav_envs Eigen3::Eigen
  PRIVATE yaml-cpp nlohmann_json::nlohmann_json OpenSSL::Crypto)
# Eigen's products stay on one thread: the learners' results must not depend on the thread
# count, and the thread budget goes to the simulator's instance loop.
target_compile_definitions(batchnav_learners PUBLIC EIGEN_DONT_PARALLELIZE)
if(BATCHNAV_BLAS)
  find_library(BATCHNAV_OPENBLAS NAMES openblas REQUIRED)
  # OpenBLAS's own cblas.h (Debian's /usr/include/<arch>/cblas.h is an alternative that may be
  # another BLAS's, without openblas_set_num_threads).
  find_path(BATCHNAV_OPENBLAS_INCLUDE cblas.h PATH_SUFFIXES openblas-pthread openblas REQUIRED)
  target_include_directories(batchnav_learners PRIVATE ${BATCHNAV_OPENBLAS_INCLUDE})
  target_compile_definitions(batchnav_learners PUBLIC EIGEN_USE_BLAS BATCHNAV_USE_OPENBLAS)
  target_link_libraries(batchnav_learners PUBLIC ${BATCHNAV_OPENBLAS})
endif()
# GCC 12 reports -Wmaybe-uninitialized inside its own AVX-512 intrinsics when it inlines
# Eigen's matrix-product kernels (a known false positive of that compiler version).
target_compile_options(batchnav_learners PUBLIC
  $<$<AND:$<CXX_COMPILER_ID:GNU>,$<VERSION_LESS:$<CXX_COMPILER_VERSION>,13>>:-Wno-maybe-uninitialized>)

# The trainer's modules: checkpoints (write order, fsync, load checks), append-only run logs,
# evaluation, the agent factory.
target_sources(batchnav_learners PRIVATE checkpoint.cpp evaluate.cpp
  make_agent.cpp run_log.cpp)
find_package(nlohmann_json 3 REQUIRED)
target_link_libraries(batchnav_learners PRIVATE nlohmann_json::nlohmann_json)
# Eigen checks each of its heap allocations against a flag tests can clear
# (Eigen::internal::set_is_malloc_allowed), so tests/test_no_alloc.cpp can show that the hot
# paths allocate nothing; set everywhere the learners' headers are, so every copy of Eigen's
# inline allocator is the same.
target_compile_definitions(batchnav_learners PUBLIC EIGEN_RUNTIME_NO_MALLOC)

# The sweeps (learners/sweep/): the spec, the SQLite store, the scheduler and the report.
# Boost.Random's Sobol sequence (header-only) draws sobol searches.
find_package(SQLite3 REQUIRED)
find_package(Boost 1.71 REQUIRED)
find_package(TBB REQUIRED)
add_library(batchnav_sweep sweep/spec.cpp sweep/store.cpp sweep/sweep.cpp sweep/report.cpp
  sweep/repro.cpp)
target_link_libraries(batchnav_sweep PUBLIC batchnav_learners
  PRIVATE SQLite::SQLite3 Boost::headers TBB::tbb yaml-cpp nlohmann_json::nlohmann_json)
# MPI (OpenMPI, libopenmpi-dev) for sweeps across machines: on when found (BATCHNAV_MPI).
# The C API from C++ (MPI_CXX_SKIP_MPICXX: not the deprecated C++ bindings).
set(MPI_CXX_SKIP_MPICXX ON)
find_package(MPI COMPONENTS CXX)
option(BATCHNAV_MPI "sweeps across machines with MPI" ${MPI_CXX_FOUND})
target_sources(batchnav_sweep PRIVATE sweep/mpi.cpp)
if(BATCHNAV_MPI)
  target_compile_definitions(batchnav_sweep PRIVATE BATCHNAV_MPI)
  target_link_libraries(batchnav_sweep PRIVATE MPI::MPI_CXX)
endif()

# The classical planners (learners/planners/): the baselines the learned policies are compared
# with.
# OMPL (libompl-dev) gives the sampling planners, RRT* and PRM (planners/sampling.cpp).
find_package(ompl REQUIRED)
add_library(batchnav_planners planners/grid.cpp planners/meta.cpp planners/sampling.cpp)
# libompl itself only: the Boost libraries OMPL_LIBRARIES also names come with it as its own
# dependencies (and Debian's libompl-dev does not pull their -dev packages in).
find_library(BATCHNAV_OMPL_LIBRARY ompl HINTS ${OMPL_LIBRARY_DIRS} REQUIRED)
target_link_libraries(batchnav_planners PUBLIC batchnav_envs PRIVATE ${BATCHNAV_OMPL_LIBRARY})
target_include_directories(batchnav_planners SYSTEM PRIVATE ${OMPL_INCLUDE_DIRS})
