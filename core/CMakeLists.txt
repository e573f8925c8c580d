find_package(PkgConfig REQUIRED)
add_library(batchnav_core atomic_file.cpp folder_lock.cpp memory.cpp stop_signal.cpp
  batch_state.cpp box2d_bridge.cpp collision.cpp config.cpp lidar.cpp map.cpp map_file.cpp
  occupancy.cpp parallel.cpp sdf_world.cpp)
target_include_directories(batchnav_core PUBLIC ${PROJECT_SOURCE_DIR})
# Cairo decodes the PNG images of map_server maps (core/map_file.cpp).
pkg_check_modules(CORE_CAIRO REQUIRED IMPORTED_TARGET cairo cairo-png)
# libsdformat (libsdformat-dev), the parser Gazebo uses, reads SDF worlds (core/sdf_world.cpp).
pkg_check_modules(CORE_SDF REQUIRED IMPORTED_TARGET sdformat12)
target_link_libraries(batchnav_core PRIVATE box2d::box2d TBB::tbb yaml-cpp PkgConfig::CORE_CAIRO
  PkgConfig::CORE_SDF)
