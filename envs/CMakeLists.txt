add_library(batchnav_envs env.cpp settings.cpp worlds.cpp)
target_link_libraries(batchnav_envs PUBLIC batchnav_core)
