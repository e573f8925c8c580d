# The pictures (Cairo: PNG and SVG from one drawing path), a library of their own so that the
# tests can draw too.
find_package(PkgConfig REQUIRED)
pkg_check_modules(CAIRO REQUIRED IMPORTED_TARGET cairo cairo-png cairo-svg)
add_library(batchnav_picture picture.cpp)
target_include_directories(batchnav_picture PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(batchnav_picture PUBLIC batchnav_envs PRIVATE PkgConfig::CAIRO)

# The program: one file per command, main.cpp dispatches.
add_executable(batchnav main.cpp common.cpp worlds.cpp config.cpp rollout.cpp render.cpp
  bench.cpp train.cpp eval.cpp sweep.cpp repro.cpp plan.cpp)
target_link_libraries(batchnav PRIVATE batchnav_picture batchnav_learners batchnav_planners batchnav_sweep
  batchnav_bench_lib CLI11::CLI11 nlohmann_json::nlohmann_json)
# `sweep report` runs scripts/sweep_plots.py of this source tree.
target_compile_definitions(batchnav PRIVATE BATCHNAV_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
