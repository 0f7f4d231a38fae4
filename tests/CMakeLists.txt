include(GoogleTest)
# Tests of the header-only real-time plumbing: tests/rt/test_<name>.cpp -> rt_test_<name>, linked
# without trocar_core (a TROCAR_RT_ONLY=ON, TROCAR_SANITIZE=thread build runs just these).
file(GLOB TROCAR_RT_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/rt/test_*.cpp)
foreach(src ${TROCAR_RT_TESTS})
  get_filename_component(name ${src} NAME_WE)
  add_executable(rt_${name} ${src})
  target_link_libraries(rt_${name} PRIVATE trocar_rt trocar_warnings GTest::gtest_main)
  set_target_properties(rt_${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  gtest_discover_tests(rt_${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600 LABELS rt)
endforeach()
# The AR application's reader of docs/shared-memory.md, in C11: keeps pose_shm.h C-compatible.
add_executable(pose_shm_reader_example rt/pose_shm_reader_example.c)
set_target_properties(pose_shm_reader_example PROPERTIES C_STANDARD 11 C_EXTENSIONS OFF)
target_compile_definitions(pose_shm_reader_example PRIVATE _POSIX_C_SOURCE=200809L)
target_link_libraries(pose_shm_reader_example PRIVATE trocar_rt trocar_warnings)
if(TROCAR_RT_ONLY)
  return()
endif()

# libFuzzer targets (tests/fuzz, clang; tests/fuzz/run.sh): a TROCAR_FUZZ build defines only
# those among the tests.
option(TROCAR_FUZZ "Build the libFuzzer targets of tests/fuzz (clang) instead of the tests" OFF)
if(TROCAR_FUZZ)
  add_subdirectory(fuzz)
  return()
endif()

# Debian's libopenigtlink (1.11) is the independent oracle for our OpenIGTLink encoder; test
# only, never linked into trocar. Its old-style config sets variables, no imported target.
# Required by default (tools/dev.sh test, CI); a build of the programs alone (the Dockerfile,
# tools/install-deps.sh --build-only) passes -DTROCAR_IGTL_ORACLE=OFF and skips test_igtl_*,
# so the image's build stage needs no test-only package.
option(TROCAR_IGTL_ORACLE "Build the test_igtl_* tests against libopenigtlink (required)" ON)
if(TROCAR_IGTL_ORACLE)
  find_package(OpenIGTLink REQUIRED CONFIG HINTS /usr/lib/openigtlink)
  find_library(OPENIGTLINK_LIBRARY NAMES ${OpenIGTLink_LIBRARIES}
               HINTS ${OpenIGTLink_LIBRARY_DIRS} REQUIRED)
endif()
# One gtest executable per unit-test file: tests/unit/test_<name>.cpp -> test_<name>.
file(GLOB TROCAR_UNIT_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/unit/test_*.cpp)
# The BlueZ look-alike and the USB board look-alike on a pty (tests/lookalike): both host the
# MetaWear board model of drivers/metamotion/board_emulator.h.
file(GLOB TROCAR_LOOKALIKE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/lookalike/*.cpp)
if(TROCAR_LOOKALIKE_SOURCES)
  add_library(trocar_lookalike STATIC ${TROCAR_LOOKALIKE_SOURCES})
  target_include_directories(trocar_lookalike PUBLIC ${PROJECT_SOURCE_DIR})
  target_link_libraries(trocar_lookalike PUBLIC trocar_metawear SDBusCpp::sdbus-c++
                        PRIVATE trocar_warnings spdlog::spdlog)
endif()
foreach(src ${TROCAR_UNIT_TESTS})
  get_filename_component(name ${src} NAME_WE)
  # test_mw_*: the MetaWear protocol, links and look-alikes, without trocar_core.
  if(name MATCHES "^test_mw_")
    add_executable(${name} ${src})
    target_link_libraries(${name} PRIVATE trocar_metawear trocar_warnings GTest::gtest_main
                          spdlog::spdlog)
    if(TARGET trocar_lookalike)
      target_link_libraries(${name} PRIVATE trocar_lookalike)
    endif()
    target_compile_definitions(${name} PRIVATE
      TROCAR_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
      TROCAR_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}")
    set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600
                         SKIP_REGULAR_EXPRESSION "\\[  SKIPPED \\]")
    continue()
  endif()
  # test_daemon*: the daemon's parts, in trocar_daemon (absent while daemon/ has no sources).
  if(name MATCHES "^test_daemon" AND NOT TARGET trocar_daemon)
    continue()
  endif()
  if(name MATCHES "^test_igtl_" AND NOT TROCAR_IGTL_ORACLE)
    continue()
  endif()
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE trocar_core trocar_warnings GTest::gtest_main
                        ${OpenCV_LIBS} yaml-cpp)
  target_compile_definitions(${name} PRIVATE
    TROCAR_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    TROCAR_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}")
  if(name MATCHES "^test_daemon")
    target_link_libraries(${name} PRIVATE trocar_daemon)
  endif()
  # The debug view's tests read its videos back.
  if(name STREQUAL "test_debug_view")
    target_link_libraries(${name} PRIVATE opencv_videoio)
  endif()
  if(name MATCHES "^test_v4l2")
    target_link_libraries(${name} PRIVATE trocar_v4l2)
  endif()
  # The window optimisation's tests use Ceres directly (cost functions, manifold checks).
  if(name MATCHES "^test_optimization")
    target_link_libraries(${name} PRIVATE Ceres::ceres GTest::gmock)
  endif()
  if(name MATCHES "^test_metamotion" OR name STREQUAL "test_daemon_live")
    target_link_libraries(${name} PRIVATE trocar_metamotion trocar_lookalike)
  endif()
  if(name MATCHES "^test_igtl_")
    target_include_directories(${name} SYSTEM PRIVATE ${OpenIGTLink_INCLUDE_DIRS})
    target_link_libraries(${name} PRIVATE ${OPENIGTLINK_LIBRARY})
  endif()
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  # The boards' tests judge stamps and loss counts made from arrival times on a real-time
  # link: they run alone, not beside a replay that takes both cores (a CI run counted 94 lost
  # for 33 missing while a window solve shared the machine).
  set(serial)
  # The live path's tests count frames delivered by emulated grabbers in real time: beside
  # another test's replay a 300 ms starvation of the emulator dropped 16 of 240 frames.
  if(name STREQUAL "test_metamotion" OR name STREQUAL "test_daemon_live")
    set(serial RUN_SERIAL TRUE)
  endif()
  # A test that needs hardware this machine lacks calls GTEST_SKIP: reported as skipped.
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600 ${serial}
                       SKIP_REGULAR_EXPRESSION "\\[  SKIPPED \\]")
endforeach()

file(GLOB TROCAR_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bench/*.cpp)
add_executable(trocar-bench ${TROCAR_BENCH_SOURCES})
target_link_libraries(trocar-bench PRIVATE trocar_core trocar_v4l2 trocar_warnings
                      benchmark::benchmark ${OpenCV_LIBS})

# The systemd unit: `systemd-analyze verify` on a copy whose ExecStart is the built trocard, or
# /bin/true while daemon/main.cpp does not exist (verify needs an existing executable).
if(TARGET trocard)
  set(TROCARD_STAND_IN $<TARGET_FILE:trocard>)
else()
  set(TROCARD_STAND_IN /bin/true)
endif()
add_test(NAME systemd_unit_verify
         COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/systemd/verify_unit.sh
                 ${PROJECT_SOURCE_DIR}/systemd/trocard.service ${TROCARD_STAND_IN}
                 ${CMAKE_CURRENT_BINARY_DIR}/systemd_unit_verify)
set_tests_properties(systemd_unit_verify PROPERTIES SKIP_RETURN_CODE 77)
