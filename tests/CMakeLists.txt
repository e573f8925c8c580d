find_package(GTest REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(TEST_CAIRO REQUIRED IMPORTED_TARGET cairo cairo-png)
include(GoogleTest)
file(GLOB BATCHNAV_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
add_executable(batchnav_tests ${BATCHNAV_TEST_SOURCES})
# Cairo here reads the pictures back (tests/test_picture.cpp).
target_link_libraries(batchnav_tests PRIVATE batchnav_learners batchnav_bench_lib batchnav_picture
  PkgConfig::TEST_CAIRO GTest::gtest_main)
gtest_discover_tests(batchnav_tests DISCOVERY_TIMEOUT 60)

# The program's bench command on named cases: one JSON row per case, each with its Box2D figure,
# and the 2-thread row (only it) with its side-by-side 1-thread figure, measured on each CPU in
# turn where there are two or more; an unknown world is an error that names it.
add_test(NAME Cli.BenchNamedCases
         COMMAND sh -c "set -e; f='${CMAKE_CURRENT_BINARY_DIR}/bench_cases.json'; rm -f \"$f\"; \
'$<TARGET_FILE:batchnav>' bench --world tb3_4x4_simple --envs 64 --threads 1 2 --seconds 0.06 \
--json \"$f\" >/dev/null; test \"$(grep -c '\"mode\": \"env\"' \"$f\")\" = 2; \
if grep -q '\"box2d_steps_per_s\": 0,' \"$f\"; then exit 1; fi; \
if grep -q '\"steps_per_s\": 0,' \"$f\"; then exit 1; fi; \
test \"$(grep -c '\"one_thread_steps_per_s\": 0,' \"$f\")\" = 1; \
grep '\"threads\": 2,' \"$f\" | grep -q '\"one_thread_steps_per_s\": [1-9]'; \
python3 '${CMAKE_CURRENT_SOURCE_DIR}/check_bench_json.py' \"$f\"")
# docs/BENCHMARKS.md's table from the JSON: the 2-thread row with its gain over 1 thread and,
# with two CPUs or more, the 1-thread figure of each.
add_test(NAME Cli.BenchMarkdown
         COMMAND sh -c "set -e; f='${CMAKE_CURRENT_BINARY_DIR}/bench_markdown.json'; rm -f \"$f\"; \
'$<TARGET_FILE:batchnav>' bench --world tb3_4x4_simple --envs 64 --threads 2 --seconds 0.03 \
--json \"$f\" >/dev/null; out=$(python3 '${PROJECT_SOURCE_DIR}/scripts/bench_markdown.py' \"$f\"); \
echo \"$out\" | grep -qE '^[|] tb3_4x4_simple [|] 10 [|] 64 [|] 2 [|] .* [|] [0-9]+[.][0-9]{2} [|] '; \
if grep -qF '\"one_thread_per_cpu\": [{' \"$f\"; then \
echo \"$out\" | grep -qE '[|] CPU [0-9]+: [0-9.e+]+, CPU [0-9]+: [0-9.e+]+ [|]$'; \
else echo \"$out\" | grep -E '^[|] tb3_4x4_simple [|] 10 [|] 64 [|] 2 [|]' | grep -qE '[|] - [|]$'; fi")
add_test(NAME Cli.BenchUnknownWorld
         COMMAND sh -c "if out=$('$<TARGET_FILE:batchnav>' bench --world nope 2>&1); then exit 1; fi; \
echo \"$out\" | grep -q \"unknown world 'nope'\"")
# The per-chunk timing tool: one row per chunk (1024 robots in chunks of 128, on 2 threads); it
# exits non-zero if the probe missed a chunk in any step.
add_test(NAME Cli.ChunkTimesOneRowPerChunk
         COMMAND sh -c "set -e; out=$('$<TARGET_FILE:batchnav_chunk_times>' --envs 1024 --threads 2 \
--steps 30); echo \"$out\" | head -1 | grep -q '1024 robots, 2 threads (the step used 2), 30 steps'; \
test \"$(echo \"$out\" | grep -cE '^ +[0-9]+ +[0-9]+-[0-9]+ ')\" = 8")
add_test(NAME Cli.ChunkTimesSplit
         COMMAND sh -c "set -e; out=$('$<TARGET_FILE:batchnav_chunk_times>' --split --envs 256 \
--steps 20); test \"$(echo \"$out\" | grep -cE '^(one env|2 envs|the same, meeting) .* [1-9][.][0-9]{3}e[+]0[5-9]')\" = 4")
# --step-times: a row of step times for 1 and for 2 threads (1024 robots: the step uses both),
# then their ratios.
add_test(NAME Cli.ChunkTimesStepTimes
         COMMAND sh -c "set -e; out=$('$<TARGET_FILE:batchnav_chunk_times>' --step-times --envs 1024 \
--steps 40); echo \"$out\" | head -1 | grep -q '1024 robots, 10 rounds of 4 steps'; \
test \"$(echo \"$out\" | grep -cE '^ +([12]) +[12]( +[0-9]+[.][0-9]){6} +[1-9][.0-9]*e[+]0[5-9]$')\" = 2; \
echo \"$out\" | grep -qE '^ +1 +1 '; echo \"$out\" | grep -qE '^ +2 +2 '; \
echo \"$out\" | tail -1 | grep -qE '^1 thread over 2 threads: min [0-9.]+ x, p10 [0-9.]+ x, median [0-9.]+ x$'")
