find_package(GTest REQUIRED)
find_package(SQLite3 REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(TEST_CAIRO REQUIRED IMPORTED_TARGET cairo cairo-png)
include(GoogleTest)
file(GLOB BATCHNAV_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
add_executable(batchnav_tests ${BATCHNAV_TEST_SOURCES})
# The example files some tests read (examples/worlds/).
target_compile_definitions(batchnav_tests PRIVATE BATCHNAV_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# Cairo here reads the pictures back (tests/test_picture.cpp).
target_link_libraries(batchnav_tests PRIVATE batchnav_learners batchnav_planners batchnav_sweep batchnav_bench_lib batchnav_picture
  PkgConfig::TEST_CAIRO SQLite::SQLite3 GTest::gtest_main)
# Under the sanitizers: LeakSanitizer ignores what fontconfig keeps for the process's life
# (tests/lsan.supp).
set(BATCHNAV_TEST_ENV "")
if(BATCHNAV_SANITIZE)
  set(BATCHNAV_TEST_ENV "LSAN_OPTIONS=suppressions=${CMAKE_CURRENT_SOURCE_DIR}/lsan.supp")
endif()
gtest_discover_tests(batchnav_tests DISCOVERY_TIMEOUT 60 PROPERTIES ENVIRONMENT "${BATCHNAV_TEST_ENV}")

# The program, batchnav_chunk_times and the scripts end to end (tests/test_cli.py): one test per
# case, named Cli.<case>.
find_package(Python3 REQUIRED COMPONENTS Interpreter)
set(BATCHNAV_CLI_CASES basics rollout_columns rollout_actions_file rollout_actions_errors
  rollout_bad_inputs render_png render_svg train_eval train_run_folder
  outputs_that_are_not_files train_ddpg bench_named_cases bench_markdown
  bench_bad_inputs bench_time_to_target bench_learners_script chunk_times_one_row_per_chunk chunk_times_split
  chunk_times_step_times sweep_run_status_report sweep_bad_specs sweep_lock
  sweep_failed_trial sweep_kill9 repro_kill9 sweep_mpi repro_study repro_parallel_mpi
  worlds_maps plan_grid plan_pairs_eval)
foreach(cli_case IN LISTS BATCHNAV_CLI_CASES)
  add_test(NAME Cli.${cli_case}
           COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/test_cli.py
                   --batchnav $<TARGET_FILE:batchnav>
                   --chunk-times $<TARGET_FILE:batchnav_chunk_times>
                   --work ${CMAKE_CURRENT_BINARY_DIR}/cli ${cli_case})
  set_tests_properties(Cli.${cli_case} PROPERTIES TIMEOUT 900 ENVIRONMENT "${BATCHNAV_TEST_ENV}")
endforeach()
# Every case of the script is listed above.
add_test(NAME Cli.AllCasesListed
         COMMAND ${CMAKE_COMMAND} -DPYTHON=${Python3_EXECUTABLE}
                 -DSCRIPT=${CMAKE_CURRENT_SOURCE_DIR}/test_cli.py "-DCASES=${BATCHNAV_CLI_CASES}"
                 -P ${CMAKE_CURRENT_SOURCE_DIR}/cli_cases_listed.cmake)
