# Measurement code shared by `batchnav bench` and the Google Benchmark binary.
find_package(nlohmann_json 3 REQUIRED)
add_library(batchnav_bench_lib bench_lib.cpp bench_learners.cpp time_to_target.cpp)
target_include_directories(batchnav_bench_lib PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(batchnav_bench_lib PUBLIC batchnav_learners nlohmann_json::nlohmann_json)

if(BATCHNAV_BENCH)
  find_package(benchmark REQUIRED)
  add_executable(batchnav_bench bench_env.cpp bench_learners_gb.cpp)
  target_link_libraries(batchnav_bench PRIVATE batchnav_bench_lib benchmark::benchmark)
endif()

# Per-chunk timings of the step (docs/BENCHMARKS.md, thread scaling).
add_executable(batchnav_chunk_times chunk_times.cpp)
target_link_libraries(batchnav_chunk_times PRIVATE batchnav_bench_lib CLI11::CLI11)
