file(GLOB TROCAR_CLI_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
# The debug view writes videos (trocar view, replay --debug-view): videoio for this binary only,
# so trocard and trocar_core do not link FFmpeg.
# (OpenCV's package config imports every module's target; the top level's components stay
# what trocar_core needs.)
if(NOT TARGET opencv_videoio)
  message(FATAL_ERROR "OpenCV's videoio module is missing (Debian: libopencv-videoio-dev)")
endif()
add_executable(trocar ${TROCAR_CLI_SOURCES})
target_include_directories(trocar PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(trocar PRIVATE trocar_daemon trocar_core trocar_warnings ${OpenCV_LIBS} opencv_videoio yaml-cpp
                      spdlog::spdlog)
