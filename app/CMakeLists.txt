find_package(ZLIB REQUIRED)
add_executable(batchnav main.cpp render.cpp)
target_link_libraries(batchnav PRIVATE batchnav_envs batchnav_bench_lib CLI11::CLI11 ZLIB::ZLIB)
