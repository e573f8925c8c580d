add_library(batchnav_envs actions_csv.cpp env.cpp settings.cpp worlds.cpp)
target_link_libraries(batchnav_envs PUBLIC batchnav_core)
