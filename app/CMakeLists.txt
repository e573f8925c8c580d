find_package(ZLIB REQUIRED)
add_executable(batchnav main.cpp learn_commands.cpp render.cpp)
target_link_libraries(batchnav PRIVATE batchnav_learners batchnav_bench_lib CLI11::CLI11 ZLIB::ZLIB)
