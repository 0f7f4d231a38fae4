# trocard: the real-time daemon. Everything but main.cpp goes into trocar_daemon, so tests can
# drive the daemon's parts (config, sources, the run loop) in-process.
file(GLOB TROCAR_DAEMON_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
list(REMOVE_ITEM TROCAR_DAEMON_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/main.cpp)
if(NOT TROCAR_DAEMON_SOURCES)
  return()
endif()
add_library(trocar_daemon STATIC ${TROCAR_DAEMON_SOURCES})
target_include_directories(trocar_daemon PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(trocar_daemon
  PUBLIC trocar_core trocar_v4l2 trocar_metamotion Threads::Threads
  PRIVATE trocar_warnings yaml-cpp spdlog::spdlog PkgConfig::SYSTEMD ${OpenCV_LIBS})
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/main.cpp)
  add_executable(trocard main.cpp)
  target_link_libraries(trocard PRIVATE trocar_daemon trocar_warnings spdlog::spdlog
                        PkgConfig::SYSTEMD)
endif()
