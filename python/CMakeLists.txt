# The Python package: batchnav._core (pybind11) and the pure-Python batchnav package over it,
# laid out in ${CMAKE_BINARY_DIR}/python so that `PYTHONPATH=build/python python3 -c "import
# batchnav"` works from the build tree. NumPy and pybind11 come from Debian (python3-numpy,
# pybind11-dev); the interpreter is the one CMake finds as Python3 (scripts/build names
# /usr/bin/python3).
find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module)
set(PYBIND11_FINDPYTHON OFF)
set(PYTHON_EXECUTABLE ${Python3_EXECUTABLE})
find_package(pybind11 2.10 CONFIG REQUIRED)

set(BATCHNAV_PY_DIR ${CMAKE_BINARY_DIR}/python/batchnav)
# NO_EXTRAS: no LTO or stripping (a plain -O3 build, like the rest).
pybind11_add_module(batchnav_python MODULE NO_EXTRAS src/module.cpp)
set_target_properties(batchnav_python PROPERTIES OUTPUT_NAME _core
  LIBRARY_OUTPUT_DIRECTORY ${BATCHNAV_PY_DIR})
target_include_directories(batchnav_python PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(batchnav_python PRIVATE batchnav_learners)

# The package's Python files next to the module, copied on every build.
file(GLOB BATCHNAV_PY_FILES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/batchnav/*.py)
set(BATCHNAV_PY_COPIES)
foreach(f IN LISTS BATCHNAV_PY_FILES)
  get_filename_component(name ${f} NAME)
  add_custom_command(OUTPUT ${BATCHNAV_PY_DIR}/${name}
    COMMAND ${CMAKE_COMMAND} -E copy_if_different ${f} ${BATCHNAV_PY_DIR}/${name}
    DEPENDS ${f})
  list(APPEND BATCHNAV_PY_COPIES ${BATCHNAV_PY_DIR}/${name})
endforeach()
add_custom_target(batchnav_python_files ALL DEPENDS ${BATCHNAV_PY_COPIES})
add_dependencies(batchnav_python batchnav_python_files)

# `cmake --install build --component python`: into the interpreter's site-packages (or
# -DBATCHNAV_PYTHON_INSTALL_DIR=...; scripts/install_python does it for any interpreter).
execute_process(COMMAND ${Python3_EXECUTABLE} -c "import sysconfig; print(sysconfig.get_paths()['platlib'])"
  OUTPUT_VARIABLE BATCHNAV_PY_SITE OUTPUT_STRIP_TRAILING_WHITESPACE)
set(BATCHNAV_PYTHON_INSTALL_DIR ${BATCHNAV_PY_SITE} CACHE PATH "where the batchnav package is installed")
install(TARGETS batchnav_python LIBRARY DESTINATION ${BATCHNAV_PYTHON_INSTALL_DIR}/batchnav
  COMPONENT python EXCLUDE_FROM_ALL)
install(FILES ${BATCHNAV_PY_FILES} DESTINATION ${BATCHNAV_PYTHON_INSTALL_DIR}/batchnav
  COMPONENT python EXCLUDE_FROM_ALL)

# pytest from ctest (python3-pytest): one test per file, the package from this build.
if(BATCHNAV_TESTS)
  file(GLOB BATCHNAV_PY_TESTS CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/tests/python/test_*.py)
  foreach(t IN LISTS BATCHNAV_PY_TESTS)
    get_filename_component(name ${t} NAME_WE)
    set(env "PYTHONPATH=${CMAKE_BINARY_DIR}/python;BATCHNAV_BIN=$<TARGET_FILE:batchnav>")
    if(BATCHNAV_SANITIZE)
      # The interpreter is not instrumented: the sanitizer runtimes are preloaded for the
      # module, and leak checking is off (CPython keeps its allocations at exit); memory errors
      # and undefined behaviour in the module still stop the test.
      execute_process(COMMAND ${CMAKE_CXX_COMPILER} -print-file-name=libasan.so
        OUTPUT_VARIABLE asan OUTPUT_STRIP_TRAILING_WHITESPACE)
      execute_process(COMMAND ${CMAKE_CXX_COMPILER} -print-file-name=libubsan.so
        OUTPUT_VARIABLE ubsan OUTPUT_STRIP_TRAILING_WHITESPACE)
      list(APPEND env "LD_PRELOAD=${asan} ${ubsan}" "ASAN_OPTIONS=detect_leaks=0:abort_on_error=1"
        "BATCHNAV_SANITIZED=1")
    endif()
    add_test(NAME Python.${name}
             COMMAND ${Python3_EXECUTABLE} -m pytest -q -p no:cacheprovider ${t})
    set_tests_properties(Python.${name} PROPERTIES TIMEOUT 900 ENVIRONMENT "${env}")
  endforeach()
endif()
