add_library(batchnav_envs actions_csv.cpp contacts.cpp env.cpp model.cpp motion.cpp observation.cpp
  reset.cpp rewards.cpp sensing.cpp settings.cpp targets.cpp worlds.cpp)
target_link_libraries(batchnav_envs PUBLIC batchnav_core)
