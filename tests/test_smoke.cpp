#include <gtest/gtest.h>
#include "envs/env.hpp"
TEST(Smoke, Builds) { batchnav::Settings s; batchnav::BatchEnv env(s); EXPECT_EQ(env.obs_dim(), 16); }
