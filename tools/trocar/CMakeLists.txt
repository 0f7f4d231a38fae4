file(GLOB TROCAR_CLI_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_executable(trocar ${TROCAR_CLI_SOURCES})
target_include_directories(trocar PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(trocar PRIVATE trocar_daemon trocar_core trocar_warnings ${OpenCV_LIBS} yaml-cpp
                      spdlog::spdlog)
