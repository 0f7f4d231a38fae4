include(GoogleTest)

# Debian's libopenigtlink (1.11) is the independent oracle for our OpenIGTLink encoder; test
# only, never linked into trocar. Its old-style config sets variables, no imported target.
find_package(OpenIGTLink REQUIRED CONFIG HINTS /usr/lib/openigtlink)
find_library(OPENIGTLINK_LIBRARY NAMES ${OpenIGTLink_LIBRARIES}
             HINTS ${OpenIGTLink_LIBRARY_DIRS} REQUIRED)
# One gtest executable per unit-test file: tests/unit/test_<name>.cpp -> test_<name>.
file(GLOB TROCAR_UNIT_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/unit/test_*.cpp)
foreach(src ${TROCAR_UNIT_TESTS})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE trocar_core trocar_warnings GTest::gtest_main
                        ${OpenCV_LIBS} yaml-cpp)
  target_compile_definitions(${name} PRIVATE
    TROCAR_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    TROCAR_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}")
  if(name MATCHES "^test_igtl_")
    target_include_directories(${name} SYSTEM PRIVATE ${OpenIGTLink_INCLUDE_DIRS})
    target_link_libraries(${name} PRIVATE ${OPENIGTLINK_LIBRARY})
  endif()
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
endforeach()

file(GLOB TROCAR_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bench/*.cpp)
add_executable(trocar-bench ${TROCAR_BENCH_SOURCES})
target_link_libraries(trocar-bench PRIVATE trocar_core trocar_warnings benchmark::benchmark
                      ${OpenCV_LIBS})
